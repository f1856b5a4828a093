//! Kinematics for placement-scan: forward kinematics of every body, the geometric Jacobian,
//! analytic OPW inverse kinematics with every branch, and a numerical fallback.
//!
//! Frames: everything is in the robot base frame unless a name says otherwise; the "tip" is the
//! URDF tip link (the flange, `tool0`), the TCP is the tip composed with the tool.

pub mod arm;
pub mod config;
pub mod fk;
pub mod numeric;
pub mod opw;
pub mod sampling;

pub use arm::ArmIk;
pub use config::{Config, Elbow, Shoulder, Wrist};
pub use fk::{Chain, KinematicsError};
pub use numeric::{NotConverged, NumericalIk};
pub use opw::{
    IkFailure, IkSolution, IkSolutions, NotOpw, OpwLanes, OpwParameters, OpwSolver, Singularity,
    LANES_GIVE_SCALAR_BITS, OPW_LANES,
};
