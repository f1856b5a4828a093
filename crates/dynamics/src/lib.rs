//! Dynamics for placement-scan: recursive Newton-Euler inverse dynamics, gravity torques and the
//! mass matrix ([`rnea`]; [`lanes`] evaluates it for eight samples at once), the drive and power model ([`drive`]), and the energy of a joint
//! trajectory ([`energy`]).
//!
//! Frames and units: joint torques are about the joint axes (N·m), gravity is a vector in the
//! robot base frame (default 9.81 m/s² along -z), power in W, energy in J.

pub mod aba;
pub mod drive;
pub mod energy;
pub mod export;
pub mod lanes;
pub mod log;
pub mod rnea;

pub use aba::{aba, AbaData};
pub use drive::{AxisCoefficients, DcLinkCycle, PowerModel, Regen};
pub use energy::{
    central_differences, trajectory_energy, EnergyQuantity, EnergySummary, EnergyWorkspace, JointTrajectory,
    NonFiniteEnergy, Sample, SampleOutput,
};
pub use lanes::{rnea_lanes, LaneData, LaneValues, LANES};
pub use rnea::{
    gravity_torques, mass_matrix, rnea, rnea_parts, rnea_with_gravity, BodyPart, DynamicsData, DynamicsModel,
    STANDARD_GRAVITY,
};

/// The errors of this crate: bad input files, inconsistent sizes, non-finite physics, I/O.
#[derive(Debug, thiserror::Error)]
pub enum DynamicsError {
    /// A bad input file (the joint log): file, line, problem and fix.
    #[error(transparent)]
    Input(#[from] ps_model::InputError),
    /// Arguments that do not fit together (a trajectory of another joint count, slices of the
    /// wrong length).
    #[error("{0}")]
    Shape(String),
    /// The physics produced NaN or infinity.
    #[error(transparent)]
    NonFinite(#[from] NonFiniteEnergy),
    #[error("cannot write the time series: {0}")]
    Io(#[from] std::io::Error),
}
