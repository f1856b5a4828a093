//! `placement-scan search ROBOT.urdf --method refine|bo|sa|random`: the lowest-energy placement
//! (and programmed speed) with fewer simulations than the grid. Maps the flags to a
//! [`ps_search::SearchSpace`], an [`ps_search::Evaluator`] and an optimiser, and runs
//! [`ps_search::minimise`].

use super::common::{print_warnings, scene_config, CellArgs, CliError, CliResult, MotionArgs, PayloadArgs, RobotArgs};
use super::energy::PowerArgs;
use crate::units::{parse_angle_rad, parse_length_m};
use clap::{Args, ValueEnum};
use ps_kinematics::Config;
use std::path::PathBuf;

mod online;
mod pareto;
/// Evaluations of refine's local stage by default: enough for Nelder-Mead to settle from three
/// starts in three dimensions (about 20 each).
pub const DEFAULT_LOCAL_EVALUATIONS: usize = 60;

/// The search methods, all behind [`ps_search::Optimizer`]: the flag's spelling of
/// [`ps_search::Method`], which builds them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// A coarse grid, then recursive refinement around every region that could still beat the
    /// best found, down to --grid; then a local optimiser below the grid (see --local).
    Refine,
    /// Bayesian optimisation: a Gaussian-process model of the energy, next candidate by
    /// expected improvement.
    Bo,
    /// Simulated annealing.
    Sa,
    /// Uniform random candidates (the baseline).
    Random,
}

#[derive(Args, Debug)]
pub struct SearchArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Search method.
    #[arg(long, value_enum, default_value = "refine")]
    pub method: Method,
    /// Finest grid spacing of `refine` (e.g. 20mm; a bare number is metres): its answer is the
    /// exhaustive scan's at this grid.
    #[arg(long, default_value = "20mm", value_name = "STEP", allow_hyphen_values = true)]
    pub grid: String,
    /// Box of work-object origins searched, in the base frame: XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX in
    /// metres (mm suffix per value accepted) [default: the scan's default box].
    #[arg(long, value_name = "XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX", allow_hyphen_values = true)]
    pub bounds: Option<String>,
    /// Work-object yaw about the vertical axis in degrees: one value (fixed), or LO..HI (searched).
    #[arg(long, default_value = "0", value_name = "DEG|LO..HI", allow_hyphen_values = true)]
    pub yaw: String,
    /// Programmed speed: one (v1000, 1000mm/s, vmax), or a range LO..HI in mm/s (searched with
    /// the placement; see --max-cycle-time) [default: the speeds the path file programs].
    #[arg(long, value_name = "SPEED|LO..HI")]
    pub speed: Option<String>,
    /// Candidates whose cycle time is above this (s) are infeasible; with a speed range, the
    /// search finds the lowest-energy placement and speed under it, and the Pareto front.
    #[arg(long = "max-cycle-time", value_name = "SECONDS")]
    pub max_cycle_time: Option<f64>,
    /// Arm configurations: `default`, `all` (the least energy is kept), or one name.
    #[arg(long, default_value = "default", value_name = "default|all|NAME")]
    pub config: String,
    /// Most evaluations (candidates simulated or rejected) [default: refine: no limit; other
    /// methods: 200].
    #[arg(long, value_name = "N")]
    pub budget: Option<usize>,
    /// Evaluations of refine's local stage (Nelder-Mead below the grid from the best grid
    /// points); 0: off.
    #[arg(long, default_value_t = DEFAULT_LOCAL_EVALUATIONS, value_name = "N")]
    pub local: usize,
    /// Seed of the random choices (bo, sa, random): same seed, same sequence.
    #[arg(long, default_value_t = 1, value_name = "S")]
    pub seed: u64,
    #[command(flatten)]
    pub motion: MotionArgs,
    #[command(flatten)]
    pub payload: PayloadArgs,
    #[command(flatten)]
    pub cell: CellArgs,
    #[command(flatten)]
    pub power: PowerArgs,
    /// Worker threads [default: all cores]. Results are identical for any number.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Output folder (search.csv, summary.json, traces of the best, report.html).
    #[arg(long, default_value = "placement-search-out", value_name = "DIR")]
    pub out: PathBuf,
    /// No progress bar and no human summary on the terminal.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the summary (summary.json) on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub online: online::OnlineArgs,
}

/// Evaluations of a search without --budget (methods other than refine).
pub const DEFAULT_BUDGET: usize = 200;

/// `LO..HI` as two numbers parsed by `item`, or one value as a fixed interval.
pub fn parse_interval(text: &str, item: impl Fn(&str) -> Result<f64, String>) -> Result<[f64; 2], String> {
    match text.split_once("..") {
        Some((lo, hi)) => Ok([item(lo.trim())?, item(hi.trim())?]),
        None => {
            let v = item(text.trim())?;
            Ok([v, v])
        }
    }
}

impl SearchArgs {
    /// The scene's settings (the one fixed speed, if any) and the speed range, if searched.
    fn scene(&self) -> Result<(ps_scan::SceneConfig, Option<[f64; 2]>), CliError> {
        let (speeds, range) = match self.speed.as_deref() {
            Some(s) if s.contains("..") => {
                let mm_s = |x: &str| {
                    x.trim_end_matches("mm/s")
                        .parse::<f64>()
                        .map_err(|e| format!("'{x}': {e}"))
                };
                let [lo, hi] = parse_interval(s, mm_s)
                    .map_err(|e| CliError::usage(format!("--speed {s}: {e} (give LO..HI in mm/s, e.g. 200..2000)")))?;
                (Vec::new(), Some([lo * 1e-3, hi * 1e-3]))
            }
            Some(s) => (vec![super::common::parse_speed(s)?], None),
            None => (Vec::new(), None),
        };
        let scene = scene_config(
            &self.robot,
            &self.payload,
            &self.motion,
            &self.cell,
            &self.power,
            speeds,
        )?;
        Ok((scene, range))
    }

    /// The box of origins (--bounds, else the scan's default box for the yaw range), the yaw
    /// interval and the speed interval searched.
    fn space(&self, scene: &ps_scan::Scene, speed_range: Option<[f64; 2]>) -> Result<ps_search::SearchSpace, CliError> {
        let yaw = parse_interval(&self.yaw, parse_angle_rad).map_err(|e| CliError::usage(format!("--yaw: {e}")))?;
        let (min, max) = match self.bounds.as_deref() {
            Some(b) => super::scan::parse_bounds(b)?,
            None => ps_scan::job::default_bounds(scene, &[yaw[0], yaw[1]])?,
        };
        Ok(ps_search::SearchSpace::new(min.into(), max.into(), yaw, speed_range)?)
    }

    /// --grid in metres.
    fn grid_m(&self) -> Result<f64, CliError> {
        parse_length_m(&self.grid, 1.0).map_err(|e| CliError::usage(format!("--grid: {e}")))
    }

    /// --max-cycle-time in seconds: finite and positive (a NaN or a negative limit would make
    /// every candidate infeasible).
    fn max_cycle_time_s(&self) -> Result<Option<f64>, CliError> {
        match self.max_cycle_time {
            Some(t) if !(t.is_finite() && t > 0.0) => Err(CliError::usage(format!(
                "--max-cycle-time {t}: the cycle-time limit must be a positive number of seconds (e.g. 3.4)"
            ))),
            t => Ok(t),
        }
    }

    /// What the optimiser of --method needs besides the space (`grid_m`: --grid in metres).
    fn method_settings(&self, grid_m: f64) -> ps_search::MethodSettings {
        ps_search::MethodSettings {
            seed: self.seed,
            grid_step_m: grid_m,
            local_evaluations: self.local,
        }
    }

    fn budget(&self) -> usize {
        self.budget.unwrap_or(DEFAULT_BUDGET)
    }

    fn configs(&self) -> Result<Vec<Config>, CliError> {
        super::scan::configs(&self.config)
    }
}

impl From<ps_search::SearchError> for CliError {
    fn from(e: ps_search::SearchError) -> Self {
        match e {
            ps_search::SearchError::Scan(e) => e.into(),
            ps_search::SearchError::Cancelled => CliError {
                message: e.to_string(),
                code: super::common::EXIT_INTERRUPTED,
            },
            e => CliError::usage(e.to_string()),
        }
    }
}

impl From<Method> for ps_search::Method {
    fn from(m: Method) -> Self {
        match m {
            Method::Refine => ps_search::Method::Refine,
            Method::Bo => ps_search::Method::Bo,
            Method::Sa => ps_search::Method::Sa,
            Method::Random => ps_search::Method::Random,
        }
    }
}

pub fn run(args: &SearchArgs, cancel: &std::sync::atomic::AtomicBool) -> CliResult {
    if args.online.is_active() {
        return online::run(args);
    }
    let started = std::time::Instant::now();
    let (scene_config, speed_range) = args.scene()?;
    let step = parse_length_m(&args.grid, 1.0).map_err(|e| CliError::usage(format!("--grid: {e}")))?;
    if !(step.is_finite() && step > 0.0) {
        return Err(CliError::usage(format!(
            "--grid {}: the grid spacing must be a positive length (e.g. 20mm)",
            args.grid
        )));
    }
    if args.budget == Some(0) {
        return Err(CliError::usage("--budget 0: give at least 1 evaluation"));
    }
    let mut evaluator = ps_search::Evaluator::load(&scene_config, &args.configs()?, args.threads)?;
    evaluator.max_cycle_time_s = args.max_cycle_time_s()?;
    print_warnings(&evaluator.scene.warnings);
    let space = args.space(&evaluator.scene, speed_range)?;
    // A bad --out is refused before the search runs.
    let out = ps_search::output::open_output(&args.out)?;
    let mut settings = ps_search::SearchSettings::new(ps_search::Method::from(args.method).name(), &space, &evaluator);
    settings.seed = args.seed;
    let bar = progress_bar(args.quiet, args.budget.filter(|_| args.method != Method::Refine));
    let progress = |n: usize| bar.set_position(n as u64);
    let (history, refine_report) = match args.method {
        Method::Refine => {
            settings.grid_step_m = Some(step);
            settings.local_evaluations = Some(args.local);
            settings.budget = args.budget;
            let mut refine = ps_search::RefineSearch::new(space, ps_search::RefineSettings::new(step), args.local)?;
            let budget = args.budget.unwrap_or(usize::MAX);
            let history = ps_search::minimise(&mut refine, &evaluator, budget, &progress, cancel)?;
            (history, Some(refine.report()))
        }
        m => {
            let budget = args.budget();
            let method = ps_search::Method::from(m);
            method.check_budget(budget)?;
            let mut optimizer = method.optimizer(space, &args.method_settings(step))?;
            settings.budget = Some(budget);
            let history = ps_search::minimise(optimizer.as_mut(), &evaluator, budget, &progress, cancel)?;
            (history, None)
        }
    };
    bar.finish_and_clear();
    let report = ps_search::SearchReport::new(
        &history,
        &evaluator,
        settings,
        refine_report,
        started.elapsed().as_secs_f64(),
    );
    let report = ps_search::output::write_search_dir(out, &history, &evaluator, report, cancel)?;
    if args.json {
        println!("{}", report.to_json());
    } else if !args.quiet {
        print_summary(&report, &args.out);
        pareto::print_co_optimum(args, &history);
    }
    if report.best.is_none() {
        return Err(CliError::negative(format!(
            "no feasible candidate in {} evaluations (see {})",
            report.counts.evaluations,
            args.out.join(ps_search::output::SEARCH_CSV).display()
        )));
    }
    Ok(())
}

/// Evaluations done (of the budget, when there is one) on stderr; hidden when stderr is not a
/// terminal or with --quiet.
fn progress_bar(quiet: bool, budget: Option<usize>) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    match budget {
        Some(n) => indicatif::ProgressBar::new(n as u64).with_style(
            indicatif::ProgressStyle::with_template("search [{bar:40}] {pos}/{len} evaluations ({elapsed}, eta {eta})")
                .expect("valid template")
                .progress_chars("=> "),
        ),
        None => indicatif::ProgressBar::new_spinner().with_style(
            indicatif::ProgressStyle::with_template("search {spinner} {pos} evaluations ({elapsed})")
                .expect("valid template"),
        ),
    }
}

/// The human summary on stdout.
fn print_summary(r: &ps_search::SearchReport, out: &std::path::Path) {
    println!(
        "{}: {} evaluations, {} full simulations, {} feasible{}",
        r.settings.method,
        r.counts.evaluations,
        r.counts.full_simulations,
        r.counts.feasible,
        if r.finished { "" } else { " (stopped at the budget)" }
    );
    if let Some(g) = &r.refine {
        println!(
            "grid: {} of {} points of the {:.0} mm grid evaluated, best {}",
            g.grid.evaluated_points,
            g.grid.grid_points,
            r.settings.grid_step_m.unwrap_or(f64::NAN) * 1e3,
            g.grid_best_j.map_or("none".into(), |e| format!("{e:.2} J"))
        );
        if let Some(l) = &g.local {
            println!(
                "local: {} evaluations ({} rejected), gain {}",
                l.evaluations,
                l.rejected,
                match (l.gain_j, l.gain_percent) {
                    (Some(j), Some(p)) => format!("{j:.3} J ({p:.3} %) over the best grid point"),
                    _ => "none (no feasible grid point)".into(),
                }
            );
        }
    }
    if let Some(b) = &r.best {
        println!(
            "best: {:.2} J at ({:.4}, {:.4}, {:.4}) m, yaw {:.2} deg{}{}{}",
            b.energy_j,
            b.position_m[0],
            b.position_m[1],
            b.position_m[2],
            b.yaw_deg,
            b.speed_mm_s.map_or(String::new(), |v| format!(", {v:.0} mm/s")),
            b.cycle_time_s.map_or(String::new(), |t| format!(", cycle {t:.3} s")),
            b.config.as_ref().map_or(String::new(), |c| format!(", {c}"))
        );
    }
    println!("outputs: {}", out.display());
}
