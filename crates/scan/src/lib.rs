//! The placement scan of placement-scan: a [`scenario::Scenario`] holds the fixed inputs and
//! evaluates one placement through the pipeline (capsule, quick check, full check, energy).

pub mod capsule;
pub mod export;
pub mod grid;
pub mod run;
pub mod scenario;

pub use capsule::Capsule;
pub use scenario::{Feasible, Rejection, Scenario, Stage, Verdict, Workspace};
