//! The placement scan as a library: load a [`ScanJob`] from a [`ScanConfig`], [`run`] it into a
//! [`RowSink`], and get a [`ScanReport`] (which serialises as `summary.json`); or let
//! [`scan_to_dir`] write the whole output folder (`placements.csv`, `heatmap.csv`, traces,
//! `summary.json`, `report.html`; SVG figures with [`scan_to_dir_with`]) all-or-nothing.
//!
//! One placement at a time: a [`Scene`] (loaded from a [`SceneConfig`]) holds one [`Scenario`]
//! per programmed speed, which checks a placement through the pipeline (capsule, quick check,
//! full check) and simulates its energy.
//!
//! A coarse scan of the bundled robot, reading the best placement:
//!
//! ```
//! use ps_scan::{run, ScanConfig, ScanJob};
//! use std::sync::atomic::AtomicBool;
//!
//! let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
//! let mut config = ScanConfig::new(repo.join("robots/irb1600/irb1600_10_12.urdf"));
//! config.grid_step_m = 0.15; // metres
//! let job = ScanJob::load(&config)?;
//! let mut rows = Vec::new(); // every evaluated candidate, in candidate order
//! let report = run(&job, &mut rows, &|_progress| {}, &AtomicBool::new(false))?;
//! let best = report.per_speed[0].best.as_ref().expect("a feasible placement");
//! println!("best: ({:.2}, {:.2}, {:.2}) m, {:.1} J", best.at.x, best.at.y, best.at.z, best.energy_j);
//! assert_eq!(report.counts.simulated, report.per_speed[0].feasible);
//! assert!(rows.len() as u64 >= report.counts.simulated);
//! # Ok::<(), ps_scan::ScanError>(())
//! ```
//!
//! Errors are one [`ScanError`]: bad input files, bad settings, output problems, cancellation.

pub mod capsule;
pub mod config;
pub mod error;
pub mod export;
pub mod figures;
pub mod grid;
pub mod html;
pub mod job;
pub mod merge;
pub mod output;
pub mod parquet;
pub mod rapid;
pub mod rejected;
pub mod report;
pub mod resume;
pub mod run;
pub mod scenario;
pub mod shard;
pub mod uncertainty;

pub use capsule::Capsule;
pub use config::{ScanConfig, SceneConfig, WorkLimits};
pub use error::ScanError;
pub use job::{ScanJob, Scene};
pub use output::{scan_to_dir, scan_to_dir_with, OutputOptions};
pub use report::ScanReport;
pub use run::{
    evaluate_placement, run, run_from, Candidate, DiscardRows, Progress, RowEncoder, RowSink, RunState, ScanRow,
};
pub use scenario::{Feasible, Rejection, Scenario, Stage, Verdict, Workspace};
