//! Collision checking for placement-scan, in the two stages of the published filter: one
//! oriented bounding box per body (fast, conservative: inflated by the clearance), and only where
//! two boxes overlap, the detailed test on the bodies' convex shapes (parry3d-f64).
//!
//! - [`shape`]: parry shapes from the model's descriptions (primitives, STL convex hulls).
//! - [`obb`]: fitting and testing oriented boxes.
//! - [`cell`]: the floor and the obstacles around the robot.
//! - [`model`]: the collision model, allowed pairs, and the per-configuration check.

pub mod cell;
pub mod model;
pub mod obb;
pub mod shape;
pub mod sweep;

pub use cell::Cell;
pub use model::{
    allowed_pairs_path, allowed_pairs_toml, load_allowed_pairs, sample_allowed_pairs, validate_clearance,
    CollisionData, CollisionError, CollisionModel, CollisionStats, Contact, DisabledPair, MAX_ALLOWED_PAIR_SAMPLES,
    MAX_CLEARANCE_M, MIN_ALLOWED_PAIR_SAMPLES,
};
pub use sweep::SweepStats;
