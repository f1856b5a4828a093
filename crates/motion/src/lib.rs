//! Motion for placement-scan: path definitions ([`path`]), the geometric path with zone blends
//! ([`geometry`]), and timing at the programmed speed with IK along the path ([`timing`]).
//!
//! Frames: path targets are TCP poses in the work-object frame; placing the work object at a pose
//! in the robot base frame moves the whole path rigidly.

pub mod arc;
pub mod error;
pub mod geometry;
pub mod jerk;
pub mod joint_move;
pub mod path;
pub mod scurve;
pub mod timing;

pub use error::MotionError;
pub use geometry::GeometricPath;
pub use path::{MoveKind, PathSpec, Speed, Target, Zone};
pub use timing::{
    estimate_samples_per_cycle, JointLimits, MotionOptions, MotionPlanner, MotionWorkspace, PathFailure, SpeedPolicy,
    TorqueLimits, CONTROLLER_TCP_ACCELERATION_CAP_M_S2, DEFAULT_JOINT_STEP_PER_M_RAD, DEFAULT_MAX_SAMPLES_PER_CYCLE,
    DEFAULT_PATH_STEP_M, DEFAULT_TCP_JERK_M_S3, MIN_PATH_STEP_M,
};

use nalgebra::{Matrix3, Vector3};
use ps_model::Pose;

/// The work-object pose in the robot base frame: origin at `origin_in_base` (m), rotated by
/// `yaw_rad` about the base's vertical axis.
pub fn work_object_pose(origin_in_base: [f64; 3], yaw_rad: f64) -> Pose {
    let (s, c) = yaw_rad.sin_cos();
    Pose::new(
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        Vector3::from(origin_in_base),
    )
}
