//! Options and helpers shared by the subcommands.

use clap::Args;
use ps_model::{DrivesChoice, RobotSetup, ToolChoice, UrdfOptions};
use std::fmt;
use std::path::PathBuf;

/// A failed command: the message for the user and the exit code (1 = negative result, 2 = error).
#[derive(Debug)]
pub struct CliError {
    pub message: String,
    pub code: i32,
}

impl CliError {
    pub fn usage(message: impl Into<String>) -> CliError {
        CliError {
            message: message.into(),
            code: 2,
        }
    }
    /// The command ran, and the answer is "no" (no IK solution, infeasible placement, ...).
    pub fn negative(message: impl Into<String>) -> CliError {
        CliError {
            message: message.into(),
            code: 1,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl From<ps_model::InputError> for CliError {
    fn from(e: ps_model::InputError) -> Self {
        CliError {
            message: e.to_string(),
            code: 2,
        }
    }
}

impl From<ps_collision::CollisionError> for CliError {
    fn from(e: ps_collision::CollisionError) -> Self {
        CliError::usage(e.to_string())
    }
}

impl From<ps_motion::MotionError> for CliError {
    fn from(e: ps_motion::MotionError) -> Self {
        CliError::usage(e.to_string())
    }
}

impl From<ps_scan::ScanError> for CliError {
    fn from(e: ps_scan::ScanError) -> Self {
        let code = match e {
            ps_scan::ScanError::Cancelled => EXIT_INTERRUPTED,
            _ => 2,
        };
        CliError {
            message: e.to_string(),
            code,
        }
    }
}

/// Exit code of a run stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report Ctrl-C).
pub const EXIT_INTERRUPTED: i32 = 130;

pub type CliResult = Result<(), CliError>;

/// The robot and what is attached to it.
#[derive(Args, Debug, Clone)]
pub struct RobotArgs {
    /// The robot's URDF (a serial chain from the root to the tip; side branches are kept at zero
    /// position). Energy needs <inertial> on every moving link, or --inertials / --estimate-inertials.
    pub urdf: PathBuf,
    /// Tip link of the chain [default: tool0, else the URDF's unique leaf link].
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
    /// Folder searched for package://NAME/... mesh paths (repeatable; ROS_PACKAGE_PATH too).
    #[arg(long = "package-path", value_name = "DIR")]
    pub package_paths: Vec<PathBuf>,
    /// Mass data overlay (TOML): per link mass, centre of mass and inertia, in the URDF link frame
    /// or in (modified) Denavit-Hartenberg frames, replacing the URDF's <inertial> of those links.
    #[arg(long, value_name = "FILE", conflicts_with = "estimate_inertials")]
    pub inertials: Option<PathBuf>,
    /// Estimate the mass data from the collision geometry at uniform density, scaled to the
    /// robot's total mass in kg (base included; e.g. the datasheet's 380): an estimate, marked so.
    #[arg(
        long = "estimate-inertials",
        value_name = "TOTAL_MASS_KG",
        allow_hyphen_values = true
    )]
    pub estimate_inertials: Option<f64>,
}

impl RobotArgs {
    pub fn urdf_options(&self) -> UrdfOptions {
        let inertials = match (&self.inertials, self.estimate_inertials) {
            (Some(file), _) => ps_model::InertialsSource::Overlay(file.clone()),
            (None, Some(total_mass_kg)) => ps_model::InertialsSource::Estimate { total_mass_kg },
            (None, None) => ps_model::InertialsSource::Urdf,
        };
        UrdfOptions {
            tip: self.tip.clone(),
            package_paths: self.package_paths.clone(),
            inertials,
        }
    }
}

/// Tool and drive data (for the commands that need mass and motors).
#[derive(Args, Debug, Clone)]
pub struct PayloadArgs {
    /// Tool file (TOML), or `none` [default: the bundled 2.8 kg tool, robots/tools/gripper_2_8kg.toml].
    #[arg(long, value_name = "FILE|none")]
    pub tool: Option<String>,
    /// Drive data file [default: <urdf stem>.drives.toml beside the URDF, if present].
    #[arg(long, value_name = "FILE")]
    pub drives: Option<PathBuf>,
}

pub fn tool_choice(arg: &Option<String>, default: ToolChoice) -> ToolChoice {
    match arg.as_deref() {
        None => default,
        Some("none") => ToolChoice::None,
        Some(p) => ToolChoice::File(PathBuf::from(p)),
    }
}

pub fn load_setup(
    robot: &RobotArgs,
    payload: Option<&PayloadArgs>,
    tool_default: ToolChoice,
    tool_arg: &Option<String>,
) -> Result<RobotSetup, CliError> {
    let drives = match payload.and_then(|p| p.drives.clone()) {
        Some(p) => DrivesChoice::File(p),
        None if payload.is_some() => DrivesChoice::BesideUrdf,
        None => DrivesChoice::None,
    };
    let setup = RobotSetup::load(
        &robot.urdf,
        &robot.urdf_options(),
        &drives,
        &tool_choice(tool_arg, tool_default),
    )?;
    for w in &setup.warnings {
        eprintln!("warning: {w}");
    }
    Ok(setup)
}

/// The robot with its drives and tool (default: the bundled tool), for the commands that need mass.
pub fn load_payload_setup(robot: &RobotArgs, payload: &PayloadArgs) -> Result<RobotSetup, CliError> {
    let setup = load_setup(robot, Some(payload), ToolChoice::Bundled, &payload.tool)?;
    setup.robot.require_mass_properties()?;
    Ok(setup)
}

/// The path and how it is timed.
#[derive(Args, Debug, Clone)]
pub struct MotionArgs {
    /// Path definition: TOML, or an ABB RAPID module (.mod, .modx, .prg: its PROC main's moves,
    /// tooldata and confdata; see the README's RAPID section) [default: the bundled ISO 9283
    /// cube, trajectories/iso9283_cube.toml].
    #[arg(long, value_name = "FILE")]
    pub trajectory: Option<PathBuf>,
    /// Controller sampling period (e.g. 4ms, 0.001s).
    #[arg(long, default_value = "4ms", value_name = "PERIOD")]
    pub dt: String,
    /// When the programmed speed would exceed a joint speed limit: slow-down (the controller slows
    /// the TCP there, the cycle time grows) or reject (the placement is infeasible).
    #[arg(long = "on-joint-speed", default_value = "slow-down", value_name = "POLICY")]
    pub on_joint_speed: ps_motion::SpeedPolicy,
    /// When the path would need more than a motor's peak torque (drives file): slow-down (the
    /// timing limits the path acceleration to what the motors give, as a controller's dynamic
    /// model does) or reject (the placement is infeasible, reason torque_limit).
    #[arg(long = "on-torque-limit", default_value = "slow-down", value_name = "POLICY")]
    pub on_torque_limit: ps_motion::SpeedPolicy,
    /// Controller cap on the TCP acceleration along the path (m/s²). The joint acceleration
    /// limits (drives file) and motor peak torques bind first at each pose, as in a controller's
    /// dynamic model; the default cap of 30 m/s² is above what the bundled arm's joints give.
    #[arg(
        long = "tcp-acc",
        default_value_t = ps_motion::CONTROLLER_TCP_ACCELERATION_CAP_M_S2,
        value_name = "M_S2",
        allow_hyphen_values = true
    )]
    pub tcp_acc: f64,
    /// Path jerk limit (m/s³) at every change of TCP acceleration, starts, stops and wherever a
    /// joint or motor limit starts or stops binding; `inf` for an acceleration-limited profile.
    #[arg(
        long = "tcp-jerk",
        default_value_t = ps_motion::DEFAULT_TCP_JERK_M_S3,
        value_name = "M_S3",
        allow_hyphen_values = true
    )]
    pub tcp_jerk: f64,
    /// Largest step of the timing grid along the path, 0.1mm to 4mm (e.g. 1mm, 0.001m; bare
    /// numbers in metres): IK, the limit curve and the speed passes run once per node, finer next
    /// to stops and in zone blends. A finer grid is slower and moves energies by about 0.1 % or
    /// less (README, "The timing grid's step") [default: 4mm].
    #[arg(long = "path-step", value_name = "LENGTH", allow_hyphen_values = true)]
    pub path_step: Option<String>,
}

impl MotionArgs {
    /// The timing options (checked by the library with the other settings).
    pub fn options(&self) -> Result<ps_motion::MotionOptions, CliError> {
        let dt = crate::units::parse_duration_s(&self.dt).map_err(|e| CliError::usage(format!("--dt: {e}")))?;
        let path_step_m = match &self.path_step {
            None => ps_motion::DEFAULT_PATH_STEP_M,
            Some(text) => match crate::units::parse_length_m(text, 1.0) {
                Ok(step) if (ps_motion::MIN_PATH_STEP_M..=ps_motion::DEFAULT_PATH_STEP_M).contains(&step) => step,
                Ok(_) => {
                    return Err(CliError::usage(format!(
                        "--path-step {text}: give a step from 0.1mm (finer is below the robot's precision) to 4mm (coarser grids are not verified to keep the joint limits), e.g. 1mm"
                    )))
                }
                Err(e) => return Err(CliError::usage(format!("--path-step: {e}"))),
            },
        };
        Ok(ps_motion::MotionOptions {
            dt,
            policy: self.on_joint_speed,
            torque_policy: self.on_torque_limit,
            tcp_acceleration_m_s2: self.tcp_acc,
            tcp_jerk_m_s3: self.tcp_jerk,
            ..Default::default()
        }
        .with_path_step(path_step_m))
    }
}

/// Parses `--speed` (v100, v500, v1000, vmax, or mm/s).
pub fn parse_speed(text: &str) -> Result<ps_motion::Speed, CliError> {
    ps_motion::Speed::parse(text).map_err(|e| CliError::usage(format!("--speed: {e}")))
}

/// Parses `--at X,Y,Z` (metres; `mm` suffix accepted per value).
pub fn parse_at(text: &str) -> Result<[f64; 3], CliError> {
    let v = crate::units::parse_list(text, |s| crate::units::parse_length_m(s, 1.0))
        .map_err(|e| CliError::usage(format!("--at: {e}")))?;
    if v.len() != 3 {
        return Err(CliError::usage(format!("--at needs X,Y,Z (3 values), got {}", v.len())));
    }
    Ok([v[0], v[1], v[2]])
}

/// Where one placement goes: the work object's origin (E1 for the ISO cube) and its yaw.
#[derive(Args, Debug, Clone)]
pub struct PlacementArgs {
    /// Work-object origin in the robot base frame: X,Y,Z in metres (or with mm suffix each, e.g. 900mm).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub at: String,
    /// Work-object rotation about the vertical axis (degrees, or with rad suffix).
    #[arg(long, default_value = "0", value_name = "DEG", allow_hyphen_values = true)]
    pub yaw: String,
    /// Programmed speed: v100, v500, v1000, vmax, or a TCP speed in mm/s [default: the path file's].
    #[arg(long, value_name = "SPEED")]
    pub speed: Option<String>,
    /// Arm configuration held along the path: shoulder-elbow-wrist (front|back, up|down, noflip|flip)
    /// [default: front-up-noflip, or a RAPID module's (its robtargets' cfx)].
    #[arg(long, value_name = "NAME")]
    pub config: Option<String>,
}

impl PlacementArgs {
    pub fn wobj_in_base(&self) -> Result<ps_model::Pose, CliError> {
        let at = parse_at(&self.at)?;
        let yaw = crate::units::parse_angle_rad(&self.yaw).map_err(|e| CliError::usage(format!("--yaw: {e}")))?;
        Ok(ps_motion::work_object_pose(at, yaw))
    }
    /// The configuration to hold: `--config`, else the one the path file programs (`programmed`,
    /// a RAPID module's cfx), else front-up-noflip. A `--config` other than the programmed one is
    /// refused.
    pub fn config(&self, programmed: Option<ps_kinematics::Config>) -> Result<ps_kinematics::Config, CliError> {
        let given = match &self.config {
            None => return Ok(programmed.unwrap_or(ps_kinematics::Config::DEFAULT)),
            Some(text) => text
                .parse::<ps_kinematics::Config>()
                .map_err(|e: String| CliError::usage(format!("--config: {e}")))?,
        };
        match programmed {
            Some(p) if p != given => Err(CliError::usage(format!(
                "--config {given}: the RAPID module programs {p} (cfx = {}) on every target; leave --config out or give --config {p}",
                p.abb_cfx()
            ))),
            _ => Ok(given),
        }
    }
}

/// The cell and collision settings.
#[derive(Args, Debug, Clone)]
pub struct CellArgs {
    /// Cell file (TOML): floor and obstacles in the robot base frame [default: a floor at z = 0].
    #[arg(long, value_name = "FILE")]
    pub cell: Option<PathBuf>,
    /// Safety margin between bodies (mm): closer counts as a collision.
    #[arg(long, default_value_t = 5.0, value_name = "MM", allow_hyphen_values = true)]
    pub clearance: f64,
}

/// The scene of a scan, check or trace: the robot with drives and tool, the path, the cell and
/// the power model, as the flags give them (`speeds` empty: the path file's own speeds).
pub fn scene_config(
    robot: &RobotArgs,
    payload: &PayloadArgs,
    motion: &MotionArgs,
    cell: &CellArgs,
    power: &super::energy::PowerArgs,
    speeds: Vec<ps_motion::Speed>,
) -> Result<ps_scan::SceneConfig, CliError> {
    let mut c = ps_scan::SceneConfig::new(&robot.urdf);
    c.urdf_options = robot.urdf_options();
    c.tool = tool_choice(&payload.tool, ToolChoice::Bundled);
    c.drives = match &payload.drives {
        Some(p) => DrivesChoice::File(p.clone()),
        None => DrivesChoice::BesideUrdf,
    };
    c.trajectory = motion.trajectory.clone();
    c.cell = cell.cell.clone();
    c.clearance_m = cell.clearance * 1e-3;
    c.speeds = speeds;
    c.motion = motion.options()?;
    c.regen = power.regen;
    c.gravity_in_base = power.gravity_in_base()?;
    Ok(c)
}

/// Prints the scene's warnings on stderr (e.g. rigid-body energies only).
pub fn print_warnings(warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

/// Everything that defines one placement job (`check`, `trace`).
#[derive(Args, Debug)]
pub struct SinglePlacementArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    #[command(flatten)]
    pub placement: PlacementArgs,
    #[command(flatten)]
    pub motion: MotionArgs,
    #[command(flatten)]
    pub payload: PayloadArgs,
    #[command(flatten)]
    pub cell: CellArgs,
    #[command(flatten)]
    pub power: super::energy::PowerArgs,
}

impl SinglePlacementArgs {
    /// Loads everything the placement needs (the same loader as the scan's, so that `check`
    /// and `scan` give the same energies for the same placement), printing its warnings.
    pub fn scenario(&self) -> Result<ps_scan::Scenario, CliError> {
        let speeds = match &self.placement.speed {
            Some(s) => vec![parse_speed(s)?],
            None => Vec::new(),
        };
        let config = scene_config(
            &self.robot,
            &self.payload,
            &self.motion,
            &self.cell,
            &self.power,
            speeds,
        )?;
        let scene = ps_scan::Scene::load(&config)?;
        print_warnings(&scene.warnings);
        scene
            .scenarios
            .into_iter()
            .next()
            .ok_or_else(|| CliError::usage("internal: a scene without a scenario"))
    }
}
