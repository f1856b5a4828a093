//! Robot model for placement-scan: an immutable description of a serial arm.
//!
//! - [`urdf::load_urdf`] reads the serial chain from a URDF (fixed joints folded, inertials merged,
//!   collision shapes resolved), [`drives::Drives`] the per-axis drive data, [`tool::Tool`] the
//!   end effector.
//! - Every check on input names the file, the element and the fix ([`error::InputError`]); input
//!   files are read through [`error::read_text`] (regular files only, size-capped, UTF-8).
//! - [`validate`] holds the one inertia check and the one shape check that the URDF, tool and
//!   cell loaders share, the drives field ranges, and the plausibility limits (mass, lengths,
//!   inertia versus size): impossible or orders-of-magnitude-off values are refused, unusual ones
//!   end up in [`RobotSetup::warnings`].
//!
//! Units are SI everywhere: m, rad, s, kg, N·m.

pub mod decimal;
pub mod drives;
pub mod error;
pub mod inertials;
pub mod io;
pub mod masses;
pub mod math;
pub mod ranges;
pub mod robot;
pub mod setup;
pub mod tool;
pub mod units;
pub mod urdf;
pub mod validate;

pub use drives::{AxisDrive, DcLink, Drives};
pub use error::InputError;
pub use inertials::InertialsSource;
pub use math::Pose;
pub use robot::{Axis, Body, BranchParent, CollisionSpec, Inertial, Joint, JointKind, Robot, ShapeSpec, SideBranch};
pub use setup::{DrivesChoice, RobotSetup, ToolChoice};
pub use tool::{FrameToml, ShapeToml, Tool};
pub use urdf::{load_urdf, UrdfOptions};
