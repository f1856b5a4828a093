//! What a scan is asked to do: the inputs (files) and every setting, in SI units, checked by
//! [`SceneConfig::validate`] and [`ScanConfig::validate`] before anything is loaded.
//!
//! A configuration starts from [`ScanConfig::new`] (the defaults of the CLI) and is changed field
//! by field; [`crate::ScanJob::load`] validates it and loads the files.

use crate::error::ScanError;
use nalgebra::Vector3;
use ps_dynamics::Regen;
use ps_kinematics::Config;
use ps_model::{DrivesChoice, ToolChoice, UrdfOptions};
use ps_motion::{MotionOptions, Speed};
use std::path::PathBuf;

/// Smallest controller sampling period accepted (s): below it a cycle has millions of samples.
pub const MIN_DT_S: f64 = 1e-4;
/// Largest controller sampling period accepted (s): above it the energy integral is too coarse.
pub const MAX_DT_S: f64 = 0.1;
/// Largest safety margin between bodies (m).
pub const MAX_CLEARANCE_M: f64 = 0.5;
/// |g| above this (m/s²) is surely a unit mistake (Earth: 9.81).
pub const MAX_GRAVITY_M_S2: f64 = 100.0;
/// Most parameter sets of an uncertainty study (each costs about a quarter of a nominal scan of
/// the placements it re-evaluates).
pub const MAX_UNCERTAINTY_SAMPLES: usize = 4096;
/// Largest yaw accepted, in turns either way: a rotation is meant within a turn or two, and far
/// beyond, an `f64` angle loses its fraction of a turn (at 1e17 degrees one step is many turns).
const MAX_YAW_TURNS: f64 = 10.0;

/// Yaws closer than this many turns (about 4e-7 degrees) are the same rotation.
const YAW_SAME_TURNS: f64 = 1e-9;
/// Most worker threads accepted.
pub const MAX_THREADS: usize = 1024;

/// Limits on the work one scan will do, checked before it starts; each is raised by its flag.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct WorkLimits {
    /// Candidates (grid points x yaws x speeds) a scan accepts (`--max-candidates`). The default
    /// admits a 5 mm grid of the bundled robot's reach with one yaw and one speed (about 1.5e8)
    /// and refuses a 1 mm grid (1.9e10 points), which would run for days and write terabytes.
    pub max_candidates: u64,
}

/// Default of [`WorkLimits::max_candidates`].
pub const DEFAULT_MAX_CANDIDATES: u64 = 200_000_000;

impl Default for WorkLimits {
    fn default() -> Self {
        WorkLimits {
            max_candidates: DEFAULT_MAX_CANDIDATES,
        }
    }
}

/// The inputs and settings that define how one placement is simulated (shared by `scan`,
/// `check` and `trace`).
#[derive(Clone, Debug)]
pub struct SceneConfig {
    /// The robot's URDF.
    pub urdf: PathBuf,
    pub urdf_options: UrdfOptions,
    pub tool: ToolChoice,
    pub drives: DrivesChoice,
    /// Path file (TOML, or a RAPID module by its extension: see [`crate::rapid`]); `None` is the
    /// bundled ISO 9283 cube.
    pub trajectory: Option<PathBuf>,
    /// Cell file (TOML); `None` is a floor at z = 0.
    pub cell: Option<PathBuf>,
    /// Safety margin between bodies (m): closer counts as a collision.
    pub clearance_m: f64,
    /// Programmed speeds, one scenario each; empty: the speeds the path file programs (per target).
    pub speeds: Vec<Speed>,
    /// Timing settings (`config` is ignored: the arm configurations are chosen per scan or check).
    pub motion: MotionOptions,
    pub regen: Regen,
    /// Gravity in the robot base frame (m/s²).
    pub gravity_in_base: Vector3<f64>,
}

impl SceneConfig {
    /// The defaults of the CLI: bundled tool, drives beside the URDF, ISO cube, floor at z = 0,
    /// 5 mm clearance, the path's own speeds, 4 ms sampling, dc-bus regeneration, Earth gravity.
    pub fn new(urdf: impl Into<PathBuf>) -> SceneConfig {
        SceneConfig {
            urdf: urdf.into(),
            urdf_options: UrdfOptions::default(),
            tool: ToolChoice::Bundled,
            drives: DrivesChoice::BesideUrdf,
            trajectory: None,
            cell: None,
            clearance_m: 0.005,
            speeds: Vec::new(),
            motion: MotionOptions::default(),
            regen: Regen::DcBus,
            gravity_in_base: Vector3::new(0.0, 0.0, -9.81),
        }
    }

    /// Checks every setting (not the files: those are checked when loaded).
    pub fn validate(&self) -> Result<(), ScanError> {
        let m = &self.motion;
        if !(MIN_DT_S..=MAX_DT_S).contains(&m.dt) {
            return Err(ScanError::settings(
                "--dt",
                format!("{} ms is outside {}..{} ms", m.dt * 1e3, MIN_DT_S * 1e3, MAX_DT_S * 1e3),
                "give the controller's sampling period, e.g. 4ms",
            ));
        }
        if !(m.tcp_acceleration_m_s2.is_finite() && m.tcp_acceleration_m_s2 > 0.0) {
            return Err(ScanError::settings(
                "--tcp-acc",
                format!("{} m/s² is not a positive acceleration", m.tcp_acceleration_m_s2),
                "give the controller cap on the TCP acceleration in m/s², e.g. 30 (the joints and motors bind below it)",
            ));
        }
        if m.tcp_jerk_m_s3.is_nan() || m.tcp_jerk_m_s3 <= 0.0 {
            return Err(ScanError::settings(
                "--tcp-jerk",
                format!("{} m/s³ is not a positive jerk", m.tcp_jerk_m_s3),
                "give the TCP jerk limit in m/s³, e.g. 50, or inf",
            ));
        }
        if !(self.clearance_m.is_finite() && (0.0..=MAX_CLEARANCE_M).contains(&self.clearance_m)) {
            return Err(ScanError::settings(
                "--clearance",
                format!(
                    "{} mm is not a margin between 0 and {} mm",
                    self.clearance_m * 1e3,
                    MAX_CLEARANCE_M * 1e3
                ),
                "give the safety margin between bodies in mm, e.g. 5",
            ));
        }
        let g = self.gravity_in_base;
        if !(g.iter().all(|v| v.is_finite()) && g.norm() <= MAX_GRAVITY_M_S2) {
            return Err(ScanError::settings(
                "--gravity",
                format!("|g| = {:.4} m/s² is not a gravity", g.norm()),
                "give gravity in the base frame in m/s², e.g. 0,0,-9.81 (ceiling-mounted: 0,0,9.81)",
            ));
        }
        // Two speeds are the same when their labels are (the labels name the trace files).
        for (i, a) in self.speeds.iter().enumerate() {
            if let Some(b) = self.speeds[..i].iter().find(|b| b.to_string() == a.to_string()) {
                return Err(ScanError::settings(
                    "--speed",
                    format!("{b} and {a} are the same speed: every placement would be evaluated twice and its trace files would overwrite each other"),
                    "list each programmed speed once",
                ));
            }
        }
        Ok(())
    }
}

/// Everything a scan is asked to do.
#[derive(Clone, Debug)]
pub struct ScanConfig {
    pub scene: SceneConfig,
    /// Grid spacing of the candidate work-object origins (m).
    pub grid_step_m: f64,
    /// Box of candidate origins in the base frame (min, max corners, m); `None`: every origin
    /// that keeps all of the path's targets inside the reach capsule, above the floor.
    pub bounds: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Work-object rotations about the vertical axis (rad).
    pub yaws_rad: Vec<f64>,
    /// Arm configurations tried per placement; the feasible one with the least energy is kept. A
    /// RAPID module's `cfx` replaces `[Config::DEFAULT]` and refuses any other list.
    pub configs: Vec<Config>,
    /// Worker threads; `None`: all cores. Results are identical for any number.
    pub threads: Option<usize>,
    pub limits: WorkLimits,
    /// The uncertainty study after the nominal scan, if wanted.
    pub uncertainty: Option<UncertaintyConfig>,
    /// Evaluate only this shard's candidates (see [`crate::shard`]).
    pub shard: crate::shard::Shard,
    /// Continue an interrupted scan from its checkpoint (see [`crate::resume`]).
    pub resume: bool,
    /// Rejected candidates as rows or counted (`--rejected`); `None`: rows unless the table
    /// would be too large (see [`crate::rejected`]).
    pub rejected: Option<crate::rejected::RejectedRows>,
    /// File format of `placements` and `heatmap` (`--format`).
    pub format: crate::parquet::OutputFormat,
}

/// `--uncertainty N --seed S [--uncertainty-top K]`: parameter sets drawn from the ranges of the
/// drives file and the mass data, re-evaluating the best placements (see [`crate::uncertainty`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UncertaintyConfig {
    pub samples: usize,
    pub seed: u32,
    /// Placements per speed; `None`: until the stopping rule says the rest cannot be near the
    /// best (see [`crate::uncertainty::Certificate`]).
    pub top: Option<usize>,
}

impl ScanConfig {
    /// The CLI's defaults ([`SceneConfig::new`]), a 20 mm grid, yaw 0, the default configuration.
    pub fn new(urdf: impl Into<PathBuf>) -> ScanConfig {
        ScanConfig {
            scene: SceneConfig::new(urdf),
            grid_step_m: 0.02,
            bounds: None,
            yaws_rad: vec![0.0],
            configs: vec![Config::DEFAULT],
            threads: None,
            limits: WorkLimits::default(),
            uncertainty: None,
            shard: crate::shard::Shard::WHOLE,
            resume: false,
            rejected: None,
            format: crate::parquet::OutputFormat::Csv,
        }
    }

    /// Checks every setting (not the files).
    pub fn validate(&self) -> Result<(), ScanError> {
        self.scene.validate()?;
        if let Some(n) = self.threads {
            if n == 0 || n > MAX_THREADS {
                return Err(ScanError::settings(
                    "--threads",
                    format!("{n} threads"),
                    format!("give 1 to {MAX_THREADS}, or leave it out to use all cores"),
                ));
            }
        }
        if self.yaws_rad.is_empty() {
            return Err(ScanError::settings(
                "--yaw",
                "no yaw given",
                "give at least one angle, e.g. 0",
            ));
        }
        for (i, &a) in self.yaws_rad.iter().enumerate() {
            if !a.is_finite() {
                return Err(ScanError::settings(
                    "--yaw",
                    format!("{a} is not an angle"),
                    "give degrees, e.g. 0,90",
                ));
            }
            if a.abs() > MAX_YAW_TURNS * std::f64::consts::TAU {
                return Err(ScanError::settings(
                    "--yaw",
                    format!("{} degrees is more than {MAX_YAW_TURNS} turns", a.to_degrees()),
                    "give the rotation within one turn, e.g. -180 to 180 degrees",
                ));
            }
            // Yaws a full turn apart place the path identically (compared on the circle).
            let same = |b: f64| {
                let f = ((a - b) / std::f64::consts::TAU).rem_euclid(1.0);
                f.min(1.0 - f) < YAW_SAME_TURNS
            };
            if let Some(&b) = self.yaws_rad[..i].iter().find(|&&b| same(b)) {
                return Err(ScanError::settings(
                    "--yaw",
                    format!(
                        "{} and {} degrees place the path the same way",
                        b.to_degrees(),
                        a.to_degrees()
                    ),
                    "list each rotation once",
                ));
            }
        }
        if self.format == crate::parquet::OutputFormat::Parquet && !self.shard.is_whole() {
            // The merge streams the shards' CSV tables; the format of the result is the merge's.
            return Err(ScanError::settings(
                "--format",
                "a shard writes CSV, which `placement-scan merge` streams",
                "leave --format out of the shard command and give --format parquet to `placement-scan merge`",
            ));
        }
        if self.uncertainty.is_some() && !self.shard.is_whole() {
            // The study re-evaluates the best placements of the whole scan: no shard knows them.
            return Err(ScanError::settings(
                "--uncertainty",
                "cannot run in a shard: it re-evaluates the best placements of the whole scan, which no single shard knows",
                "run the shards and `placement-scan merge` without --uncertainty, then the study on one machine \
                 (same flags with --uncertainty N, no --shard; its cost is the scan plus the re-evaluated top placements)",
            ));
        }
        if let Some(u) = &self.uncertainty {
            if !(2..=MAX_UNCERTAINTY_SAMPLES).contains(&u.samples) {
                return Err(ScanError::settings(
                    "--uncertainty",
                    format!("{} parameter sets", u.samples),
                    format!("give 2 to {MAX_UNCERTAINTY_SAMPLES} (64 is a good start)"),
                ));
            }
            if u.top == Some(0) {
                return Err(ScanError::settings(
                    "--uncertainty-top",
                    "0 placements",
                    "give at least 1, or leave it out to let the stopping rule decide",
                ));
            }
        }
        if self.configs.is_empty() {
            return Err(ScanError::settings(
                "--config",
                "no arm configuration given",
                "use default, all, or a name such as front-up-noflip",
            ));
        }
        for (i, c) in self.configs.iter().enumerate() {
            if self.configs[..i].contains(c) {
                return Err(ScanError::settings(
                    "--config",
                    format!("{c} is listed twice"),
                    "list each configuration once",
                ));
            }
        }
        if let Some((lo, hi)) = &self.bounds {
            for a in 0..3 {
                if !(lo[a].is_finite() && hi[a].is_finite()) || lo[a] > hi[a] {
                    return Err(ScanError::settings(
                        "--bounds",
                        format!(
                            "along {}: [{}, {}] m is empty or not finite",
                            ["x", "y", "z"][a],
                            lo[a],
                            hi[a]
                        ),
                        "give XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX with each minimum at most its maximum",
                    ));
                }
            }
        }
        Ok(())
    }
}
