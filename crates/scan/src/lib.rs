//! The placement scan of placement-scan: a [`scenario::Scenario`] holds the fixed inputs; the
//! scan evaluates candidate work-object placements against it.

pub mod scenario;

pub use scenario::{Scenario, Workspace};
