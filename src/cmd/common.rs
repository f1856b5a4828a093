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

pub type CliResult = Result<(), CliError>;

/// The robot and what is attached to it.
#[derive(Args, Debug, Clone)]
pub struct RobotArgs {
    /// The robot's URDF (serial chain with <inertial> on every moving link).
    pub urdf: PathBuf,
    /// Tip link of the chain [default: tool0, else the URDF's unique leaf link].
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
    /// Folder searched for package://NAME/... mesh paths (repeatable; ROS_PACKAGE_PATH too).
    #[arg(long = "package-path", value_name = "DIR")]
    pub package_paths: Vec<PathBuf>,
}

impl RobotArgs {
    pub fn urdf_options(&self) -> UrdfOptions {
        UrdfOptions {
            tip: self.tip.clone(),
            package_paths: self.package_paths.clone(),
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
    Ok(RobotSetup::load(
        &robot.urdf,
        &robot.urdf_options(),
        &drives,
        &tool_choice(tool_arg, tool_default),
    )?)
}
