//! Loading a scan: from a [`SceneConfig`] to a [`Scene`] (robot, drives, tool, path, cell,
//! collision model, one [`Scenario`] per programmed speed), and from a [`ScanConfig`] to a
//! [`ScanJob`] (the scene plus the grid, yaws and configurations).

use crate::capsule::Capsule;
use crate::config::{ScanConfig, SceneConfig, WorkLimits};
use crate::error::ScanError;
use crate::grid::Grid;
use crate::report::{InputRecord, PairsSource};
use crate::scenario::Scenario;
use nalgebra::Vector3;
use ps_collision::CollisionModel;
use ps_kinematics::Config;
use ps_model::RobotSetup;
use ps_motion::PathSpec;
use std::path::Path;

/// Allowed-collision pairs sampled on the fly (when no file fits) use this many configurations,
/// as `placement-scan collision-pairs` does by default.
pub const ON_THE_FLY_PAIR_SAMPLES: u64 = 20_000;

/// The label of a scenario's speed in every output: the programmed speed (`v1000`, `vmax`), or
/// `as-programmed` when the path file gives its moves different speeds.
pub fn speed_label(path: &PathSpec) -> String {
    let mut speeds = path.targets.iter().skip(1).map(|t| t.speed);
    match speeds.next() {
        Some(first) if speeds.all(|s| s == first) => first.to_string(),
        Some(_) => "as-programmed".into(),
        None => "none".into(),
    }
}

/// Everything fixed while placements are simulated: shared by `scan`, `check` and `trace`.
#[derive(Clone, Debug)]
pub struct Scene {
    pub config: SceneConfig,
    /// The path as its file programs it (before any `speeds` override).
    pub path: PathSpec,
    /// The arm configuration the path file programs (a RAPID module's confdata `cfx`), if any.
    pub programmed_config: Option<Config>,
    /// One per programmed speed (per entry of `config.speeds`, or one for the path's own speeds).
    pub scenarios: Vec<Scenario>,
    /// Output label of each scenario's speed (see [`speed_label`]).
    pub speed_labels: Vec<String>,
    /// Where the allowed-collision pairs came from.
    pub collision_pairs: PairsSource,
    /// Things the user should know about the results (printed by the CLI, kept in the report).
    pub warnings: Vec<String>,
    /// The uncertain parameters with their ranges (from the drives file and the mass data).
    pub parameter_ranges: Vec<crate::uncertainty::ParameterRange>,
    /// Ranges in the files that the uncertainty study does not draw from, and why.
    pub parameter_notes: Vec<String>,
    /// The input files with their SHA-256 hashes, taken right after loading them.
    pub inputs: crate::report::Inputs,
}

impl Scene {
    /// Validates the settings and loads every input file.
    pub fn load(config: &SceneConfig) -> Result<Scene, ScanError> {
        config.validate()?;
        let mut setup = RobotSetup::load(&config.urdf, &config.urdf_options, &config.drives, &config.tool)?;
        let mut module_warnings = Vec::new();
        let (path, programmed_config, start_seed) = match &config.trajectory {
            Some(p) if ps_rapid::is_rapid_path(p) => {
                let program = ps_rapid::load_module(p)?;
                program.check_jointtargets(p, &setup.robot)?;
                module_warnings = crate::rapid::apply_module_tool(&mut setup, &program, p)?;
                let seed = ps_rapid::seed_of_confdata(&program.start_confdata, setup.robot.dof());
                (program.path, Some(program.config), seed)
            }
            Some(p) => (PathSpec::load(p)?, None, None),
            None => (PathSpec::bundled_iso_cube(), None, None),
        };
        let mut warnings = setup.warnings.clone();
        warnings.extend(module_warnings);
        if setup.drives.is_none() {
            warnings.push(format!(
                "no drives file (looked for {}): energies are rigid-body mechanical work only, without friction, \
                 gear, motor or drive losses, and far below what a power meter would see; give --drives FILE",
                ps_model::Drives::default_path_for(&config.urdf)
                    .unwrap_or_else(|| config.urdf.with_extension("drives.toml"))
                    .display()
            ));
        }
        let (collision, collision_pairs) =
            load_collision_model(&setup, &config.urdf, config.cell.as_deref(), config.clearance_m)?;
        if let PairsSource::Sampled { reason } = &collision_pairs {
            warnings.push(format!(
                "{reason}: allowed collision pairs sampled now from {ON_THE_FLY_PAIR_SAMPLES} configurations \
                 (`placement-scan collision-pairs` writes the file)"
            ));
        }
        let power = ps_dynamics::PowerModel::try_new(setup.drives.as_ref(), config.regen)
            .map_err(|e| ScanError::settings("--regen", e, "or choose dc-bus, none or full"))?;
        let paths: Vec<PathSpec> = if config.speeds.is_empty() {
            vec![path.clone()]
        } else {
            config.speeds.iter().map(|&s| path.with_speed(s)).collect()
        };
        let speed_labels = paths.iter().map(speed_label).collect();
        let scenarios: Vec<Scenario> = paths
            .into_iter()
            .map(|p| {
                let mut sc = Scenario::new(
                    setup.clone(),
                    p,
                    power.clone(),
                    config.motion.clone(),
                    collision.clone(),
                )?;
                sc.set_gravity(config.gravity_in_base);
                sc.programmed_config = programmed_config;
                sc.programmed_start_seed = start_seed.clone();
                Ok(sc)
            })
            .collect::<Result<_, ps_motion::MotionError>>()?;
        let masses = match ps_model::masses::masses_path_for(&config.urdf) {
            // An overlay's or an estimate's mass data replaces the URDF's, and its ranges too.
            _ if config.urdf_options.inertials != ps_model::InertialsSource::Urdf => setup.robot.mass_ranges.clone(),
            Some(p) => ps_model::masses::load_mass_ranges(&p, &setup.robot)?,
            None => Vec::new(),
        };
        let (parameter_ranges, parameter_notes) = crate::uncertainty::parameter_ranges(&setup, &masses);
        let mut scene = Scene {
            config: config.clone(),
            path,
            programmed_config,
            scenarios,
            speed_labels,
            collision_pairs,
            warnings,
            parameter_ranges,
            parameter_notes,
            inputs: crate::report::Inputs::default(),
        };
        scene.inputs = scene.input_records();
        Ok(scene)
    }

    /// The robot, drives and tool (the same in every scenario).
    pub fn setup(&self) -> &RobotSetup {
        &self.scenarios[0].setup
    }

    /// The reach capsule (the same in every scenario).
    pub fn capsule(&self) -> &Capsule {
        &self.scenarios[0].capsule
    }

    /// Whether energies include the drive model (false: rigid-body mechanical work only).
    pub fn has_drives(&self) -> bool {
        self.scenarios[0].power.has_drives()
    }

    /// Reads the input files again for their SHA-256 hashes (done once, by [`Scene::load`]).
    fn input_records(&self) -> crate::report::Inputs {
        let setup = self.setup();
        let tool = setup.tool.as_ref().map(|t| {
            if t.source.to_string_lossy().ends_with("(bundled)") {
                InputRecord::bundled(ps_model::tool::BUNDLED_TOOL_NAME, ps_model::tool::BUNDLED_TOOL_TOML)
            } else {
                InputRecord::file(&t.source)
            }
        });
        let trajectory = match &self.config.trajectory {
            Some(p) => InputRecord::file(p),
            None => InputRecord::bundled(
                ps_motion::path::BUNDLED_ISO_CUBE_NAME,
                ps_motion::path::BUNDLED_ISO_CUBE_TOML,
            ),
        };
        crate::report::Inputs {
            urdf: InputRecord::file(&self.config.urdf),
            drives: setup.drives.as_ref().map(|d| InputRecord::file(&d.source)),
            tool,
            trajectory,
            cell: self.config.cell.as_deref().map(InputRecord::file),
            collision_pairs: self.collision_pairs.clone(),
        }
    }
}

/// The collision model of the robot and tool in the cell, with the allowed pairs from
/// `<urdf stem>.collision.toml`, or sampled now when that file is missing.
pub fn load_collision_model(
    setup: &RobotSetup,
    urdf: &Path,
    cell: Option<&Path>,
    clearance_m: f64,
) -> Result<(CollisionModel, PairsSource), ScanError> {
    let cell_model = match cell {
        Some(p) => ps_collision::Cell::load(p)?,
        None => ps_collision::Cell::floor_only(),
    };
    let acm_path = ps_collision::allowed_pairs_path(urdf);
    let loaded = if acm_path.is_file() {
        match ps_collision::load_allowed_pairs(&acm_path, &setup.robot, clearance_m) {
            Ok(pairs) => Ok(pairs),
            // Pairs never in contact at one clearance may touch at another: sample anew.
            Err(ps_collision::CollisionError::ClearanceMismatch { file_m, .. }) => Err(format!(
                "{} was sampled at clearance {} mm, this run uses {} mm",
                acm_path.display(),
                file_m * 1e3,
                clearance_m * 1e3
            )),
            Err(e) => return Err(e.into()),
        }
    } else {
        Err(format!("no {}", acm_path.display()))
    };
    let (allowed, source) = match loaded {
        Ok(pairs) => (pairs, PairsSource::File(InputRecord::file(&acm_path))),
        Err(reason) => (
            ps_collision::sample_allowed_pairs(&setup.robot, clearance_m, ON_THE_FLY_PAIR_SAMPLES)?,
            PairsSource::Sampled { reason },
        ),
    };
    let model = CollisionModel::new(&setup.robot, setup.tool.as_ref(), &cell_model, &allowed, clearance_m)?;
    Ok((model, source))
}

/// A loaded scan: the scene, the grid and what is tried at every grid point.
#[derive(Clone, Debug)]
pub struct ScanJob {
    pub scene: Scene,
    pub grid: Grid,
    /// Work-object rotations about the vertical axis (rad).
    pub yaws_rad: Vec<f64>,
    pub configs: Vec<Config>,
    pub threads: Option<usize>,
    pub limits: WorkLimits,
    /// Candidates evaluated per parallel chunk.
    pub chunk: usize,
    /// Least time between two checkpoints of a checkpointing sink (a chunk's rows and the
    /// state after it; see [`crate::resume`]): `--resume` redoes at most about this much work.
    pub checkpoint_interval: std::time::Duration,
    /// The uncertainty study to run after the scan, with the scene's parameter ranges.
    pub uncertainty: Option<crate::uncertainty::UncertaintySettings>,
    /// The part of the candidates this run evaluates (`--shard I/N`; whole by default).
    pub shard: crate::shard::Shard,
    /// Continue from the checkpoint of an interrupted run into the same folder (`--resume`).
    pub resume: bool,
    /// Rejected candidates as rows or counted; `None`: rows unless too many.
    pub rejected: Option<crate::rejected::RejectedRows>,
    /// File format of `placements` and `heatmap`.
    pub format: crate::parquet::OutputFormat,
}

/// Candidates per parallel chunk: large enough to keep every core busy, small enough that
/// cancellation and progress come often.
pub const CHUNK_CANDIDATES: usize = 4096;

/// Default of [`ScanJob::checkpoint_interval`]: a checkpoint fsyncs the two row files and
/// writes the state (three fsyncs, 2-15 ms each on the development VM's disk), which after every
/// chunk (about 9 a second at 20 mm) kept the thread that writes the rows waiting 2.9 s of a
/// 20 s scan; every 2 s it is a few dozen waits, and a resumed run redoes at most 2 s of work.
pub const CHECKPOINT_INTERVAL: std::time::Duration = std::time::Duration::from_secs(2);

impl ScanJob {
    /// Validates the configuration, loads the inputs and sizes the grid (refusing one past
    /// `config.limits`).
    pub fn load(config: &ScanConfig) -> Result<ScanJob, ScanError> {
        config.validate()?;
        let mut scene = Scene::load(&config.scene)?;
        // A scan ranks by energy: refused before any work when the robot has no mass data.
        scene.setup().robot.require_mass_properties()?;
        if config.uncertainty.is_some() {
            let notes = scene.parameter_notes.clone();
            scene.warnings.extend(notes);
        }
        let (min, max) = match config.bounds {
            Some(b) => b,
            None => default_bounds(&scene, &config.yaws_rad)?,
        };
        let grid = Grid::new(min, max, config.grid_step_m).map_err(|e| {
            ScanError::settings(
                if config.bounds.is_some() {
                    "--grid/--bounds"
                } else {
                    "--grid"
                },
                e,
                "choose a grid spacing of 1 mm or more and bounds that hold at least one grid point",
            )
        })?;
        let candidates = grid.len() as u128 * config.yaws_rad.len() as u128 * scene.scenarios.len() as u128;
        if candidates > config.limits.max_candidates as u128 {
            return Err(ScanError::settings(
                "--grid",
                format!(
                    "{} grid points x {} yaws x {} speeds = {candidates} candidates is more than the limit of {} \
                     (at the 20 mm grid's rate of about 80,000 candidates per second per core this would take {:.1} core-hours)",
                    grid.len(),
                    config.yaws_rad.len(),
                    scene.scenarios.len(),
                    config.limits.max_candidates,
                    candidates as f64 / 80_000.0 / 3600.0
                ),
                "use a coarser --grid or smaller --bounds, or raise the limit with --max-candidates N",
            ));
        }
        // A RAPID module's confdata fixes the configuration: `default` means it.
        let configs = match scene.programmed_config {
            None => config.configs.clone(),
            Some(c) if config.configs == [Config::DEFAULT] || config.configs == [c] => vec![c],
            Some(c) => {
                return Err(ScanError::settings(
                    "--config",
                    format!(
                        "the RAPID module programs the configuration {c} (cfx = {}) on every target; other configurations would not run its program",
                        c.abb_cfx()
                    ),
                    format!("leave --config at default (the module's), or give --config {c}"),
                ))
            }
        };
        let uncertainty = match config.uncertainty {
            None => None,
            Some(_) if scene.parameter_ranges.is_empty() => {
                return Err(ScanError::settings(
                    "--uncertainty",
                    "the drives file and the mass data give no parameter ranges",
                    "give ranges in the drives file (e.g. coulomb_friction_nm = { nominal = 0.2, low = 0.1, high = 0.4 }) or a <stem>.masses.toml beside the URDF",
                ))
            }
            Some(u) => Some(crate::uncertainty::UncertaintySettings {
                samples: u.samples,
                seed: u.seed,
                top: u.top,
                parameters: scene.parameter_ranges.clone(),
            }),
        };
        Ok(ScanJob {
            uncertainty,
            scene,
            grid,
            // `+ 0.0` makes a yaw of -0 the yaw 0 (the rows would write "-0").
            yaws_rad: config.yaws_rad.iter().map(|yaw| yaw + 0.0).collect(),
            configs,
            threads: config.threads,
            limits: config.limits,
            chunk: CHUNK_CANDIDATES,
            // The test hook that kills the run at a given chunk's checkpoint needs one per chunk.
            checkpoint_interval: if std::env::var_os(crate::resume::KILL_AFTER_CHUNK_ENV).is_some() {
                std::time::Duration::ZERO
            } else {
                CHECKPOINT_INTERVAL
            },
            shard: config.shard,
            resume: config.resume,
            rejected: config.rejected,
            format: config.format,
        })
    }

    /// The job's own pool of worker threads (`threads`, or one per core) and its size. A pool of
    /// its own, not rayon's global one, so that a program can run jobs of different widths.
    pub fn worker_pool(&self) -> Result<(rayon::ThreadPool, usize), ScanError> {
        worker_pool(self.threads)
    }

    /// Checks what `run` relies on, for a job whose public fields a program changed after
    /// [`ScanJob::load`].
    pub fn check(&self) -> Result<(), ScanError> {
        let broken = |what: &str| {
            Err(ScanError::settings(
                "ScanJob",
                format!("{what} (the job was changed after ScanJob::load)"),
                "change the ScanConfig and load the job again",
            ))
        };
        if self.configs.is_empty() {
            return broken("no arm configuration");
        }
        if self.yaws_rad.is_empty() {
            return broken("no yaw");
        }
        if self.scene.scenarios.is_empty() || self.scene.speed_labels.len() != self.scene.scenarios.len() {
            return broken("no scenario, or not one speed label per scenario");
        }
        if self.chunk == 0 {
            return broken("a chunk of 0 candidates");
        }
        Ok(())
    }

    /// Candidates = grid points x yaws x speeds.
    pub fn candidates(&self) -> u64 {
        self.grid.len() * self.yaws_rad.len() as u64 * self.scene.scenarios.len() as u64
    }

    /// Candidates of this run's shard ([`ScanJob::shard`]): all of them when unsharded.
    pub fn shard_candidates(&self) -> u64 {
        self.shard.grid_points(self.grid.len()) * self.yaws_rad.len() as u64 * self.scene.scenarios.len() as u64
    }
}

/// A pool of `threads` worker threads (`None`: one per core) and its size: the scan's, the
/// search's and any other program's that evaluates placements in parallel.
pub fn worker_pool(threads: Option<usize>) -> Result<(rayon::ThreadPool, usize), ScanError> {
    let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| {
            ScanError::settings(
                "--threads",
                format!("cannot start {threads} worker threads: {e}"),
                "give fewer --threads",
            )
        })?;
    Ok((pool, threads))
}

/// The default box of candidate origins: every origin that can put all of the path's targets
/// inside the reach capsule (for some yaw in the scan) and above the floor. A placement outside it
/// has a target out of reach, so nothing feasible is left out.
pub fn default_bounds(scene: &Scene, yaws_rad: &[f64]) -> Result<(Vector3<f64>, Vector3<f64>), ScanError> {
    let capsule = scene.capsule();
    let (cap_lo, cap_hi) = capsule.bounds();
    // Absolute joint targets (MoveAbsJ) are reachable wherever the work object is.
    let offsets: Vec<Vector3<f64>> = scene
        .path
        .targets
        .iter()
        .filter(|t| t.move_kind.absolute_joints().is_none())
        .map(|t| t.tcp_in_wobj.translation)
        .collect();
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for &yaw in yaws_rad {
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        // origin + R d_k must lie in the capsule's box for every target k.
        let mut ylo = Vector3::repeat(f64::NEG_INFINITY);
        let mut yhi = Vector3::repeat(f64::INFINITY);
        for d in &offsets {
            let rd = rot * d;
            ylo = ylo.sup(&(cap_lo - rd));
            yhi = yhi.inf(&(cap_hi - rd));
        }
        lo = lo.inf(&ylo);
        hi = hi.sup(&yhi);
    }
    let top_of_reach = capsule.z_high + capsule.radius;
    if (0..3).any(|a| lo[a] > hi[a]) {
        return Err(ScanError::settings(
            "--trajectory",
            "no work-object origin puts every target of the path inside the robot's reach",
            "check the path's target positions (metres, relative to the work object)",
        ));
    }
    if let Some(floor_z) = scene.scenarios[0].collision.floor_z {
        // Every target above the floor (yaw turns about z, so heights do not depend on it).
        let lowest_offset = offsets.iter().map(|d| d.z).fold(f64::INFINITY, f64::min);
        lo.z = lo.z.max(floor_z - lowest_offset);
        if floor_z >= top_of_reach || lo.z > hi.z {
            return Err(ScanError::settings(
                "--cell",
                format!(
                    "with the floor at z = {floor_z} m, no placement keeps the whole path above the floor and within reach (the reach capsule's top is z = {top_of_reach:.4} m)"
                ),
                "check the cell file's floor_z_m (base frame, metres)",
            ));
        }
    }
    Ok((lo, hi))
}
