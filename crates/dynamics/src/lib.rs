//! Dynamics for placement-scan: recursive Newton-Euler inverse dynamics, gravity torques and the
//! mass matrix ([`rnea`]), the drive and power model ([`drive`]), and the energy of a joint
//! trajectory ([`energy`]).
//!
//! Frames and units: joint torques are about the joint axes (N·m), gravity is a vector in the
//! robot base frame (default 9.81 m/s² along -z), power in W, energy in J.

pub mod aba;
pub mod drive;
pub mod energy;
pub mod export;
pub mod rnea;

pub use aba::{aba, AbaData};
pub use drive::{PowerModel, Regen};
pub use energy::{
    central_differences, trajectory_energy, EnergySummary, EnergyWorkspace, JointTrajectory, SampleOutput,
};
pub use rnea::{gravity_torques, mass_matrix, rnea, rnea_with_gravity, DynamicsData, DynamicsModel, STANDARD_GRAVITY};
