//! `search --ask STATE.json` / `search --tell STATE.json --energy E`: the search against a real
//! robot, one candidate at a time, through [`ps_search::OnlineSearch`].

use super::SearchArgs;
use crate::cmd::common::{CliError, CliResult};
use clap::Args;
use ps_search::{Asked, Evaluation, Measured, OnlineSearch, Point, SearchError, StateSettings};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct OnlineArgs {
    /// Online use with a real robot: print the next candidate to try (placement, yaw, speed) and
    /// record it as pending in STATE.json (created with these settings on first use; asking again
    /// before --tell prints the same candidate). Nothing is simulated.
    #[arg(long, value_name = "STATE.json", conflicts_with = "tell")]
    pub ask: Option<PathBuf>,
    /// Record the measured result of the pending candidate of STATE.json: --energy (and
    /// --cycle-time), or --infeasible. Give the same settings as to --ask.
    #[arg(long, value_name = "STATE.json")]
    pub tell: Option<PathBuf>,
    /// With --tell: the measured motor energy of one cycle (J).
    #[arg(
        long,
        value_name = "J",
        requires = "tell",
        conflicts_with = "infeasible",
        allow_hyphen_values = true
    )]
    pub energy: Option<f64>,
    /// With --tell --energy: the measured cycle time (s); needed with --max-cycle-time.
    #[arg(
        long = "cycle-time",
        value_name = "SECONDS",
        requires = "energy",
        allow_hyphen_values = true
    )]
    pub cycle_time: Option<f64>,
    /// With --tell: the robot could not run the candidate, and why (e.g. "protective stop").
    #[arg(long, value_name = "REASON", requires = "tell")]
    pub infeasible: Option<String>,
}

impl OnlineArgs {
    pub fn is_active(&self) -> bool {
        self.ask.is_some() || self.tell.is_some()
    }
}

/// The settings recorded in (and checked against) the state file.
fn settings(
    args: &SearchArgs,
    scene: &ps_scan::Scene,
    speed_range: Option<[f64; 2]>,
) -> Result<StateSettings, CliError> {
    let space = args.space(scene, speed_range)?;
    let speed = match (&args.speed, speed_range) {
        (_, Some(_)) => "searched".to_owned(),
        (Some(s), None) => format!("{:?}", crate::cmd::common::parse_speed(s)?),
        (None, None) => "the path's own".to_owned(),
    };
    let configs = args
        .configs()?
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let options = BTreeMap::from([
        ("config".to_owned(), configs),
        ("grid_m".to_owned(), args.grid_m()?.to_string()),
        ("local".to_owned(), args.local.to_string()),
        ("speed".to_owned(), speed),
    ]);
    Ok(StateSettings {
        method: ps_search::Method::from(args.method).name().to_owned(),
        seed: args.seed,
        budget: args.budget(),
        space,
        max_cycle_time_s: args.max_cycle_time_s()?,
        options,
        inputs: StateSettings::input_hashes(&scene.inputs),
    })
}

pub fn run(args: &SearchArgs) -> CliResult {
    let o = &args.online;
    let (scene_config, speed_range) = args.scene()?;
    // The scene is loaded for the default box and the input files' hashes; the robot, not the
    // simulator, gives the energies, so mass data are not required.
    let scene = ps_scan::Scene::load(&scene_config)?;
    let settings = settings(args, &scene, speed_range)?;
    ps_search::Method::from(args.method).check_budget(settings.budget)?;
    let grid_m = args.grid_m()?;
    let build = |s: &StateSettings| -> Result<Box<dyn ps_search::Optimizer>, SearchError> {
        let mut method_settings = args.method_settings(grid_m);
        method_settings.seed = s.seed;
        ps_search::Method::from_name(&s.method)?.optimizer(s.space, &method_settings)
    };
    let fixed_speed = fixed_speed_label(&settings);
    if let Some(path) = &o.ask {
        let mut online = OnlineSearch::open(path, settings, &build)?;
        let asked = online.ask()?;
        print_asked(args, &online, &asked, &fixed_speed);
        return Ok(());
    }
    let Some(path) = &o.tell else {
        return Ok(());
    };
    let measured = match (o.energy, &o.infeasible) {
        (Some(energy_j), None) => Measured::Result {
            energy_j,
            cycle_time_s: o.cycle_time,
        },
        (None, Some(reason)) => Measured::Infeasible { reason: reason.clone() },
        _ => {
            return Err(CliError::usage(
                "--tell needs the result: --energy J (and --cycle-time S), or --infeasible REASON",
            ))
        }
    };
    let mut online = OnlineSearch::open(path, settings, &build)?;
    let told = online.tell(measured)?.clone();
    print_told(args, &online, &told, &fixed_speed);
    Ok(())
}

/// What the speed of a candidate is when the point does not carry one.
fn fixed_speed_label(settings: &StateSettings) -> String {
    settings.options.get("speed").cloned().unwrap_or_default()
}

fn candidate_json(p: &Point, fixed_speed: &str) -> serde_json::Value {
    let [x, y, z] = p.position_m;
    json!({
        "x_m": x, "y_m": y, "z_m": z,
        "x_mm": x * 1e3, "y_mm": y * 1e3, "z_mm": z * 1e3,
        "yaw_rad": p.yaw_rad, "yaw_deg": p.yaw_rad.to_degrees(),
        "speed_mm_s": p.speed_m_s.map(|v| v * 1e3),
        "speed": p.speed_m_s.map_or_else(|| fixed_speed.to_owned(), |v| format!("{:.1} mm/s", v * 1e3)),
        // The exact candidate, as the state file records it.
        "point": p,
    })
}

fn candidate_text(p: &Point, fixed_speed: &str) -> String {
    let [x, y, z] = p.position_m;
    let speed = p
        .speed_m_s
        .map_or_else(|| fixed_speed.to_owned(), |v| format!("{:.1} mm/s", v * 1e3));
    format!(
        "  x     {x:.5} m ({:.2} mm)\n  y     {y:.5} m ({:.2} mm)\n  z     {z:.5} m ({:.2} mm)\n  yaw   {:.3} deg\n  speed {speed}",
        x * 1e3,
        y * 1e3,
        z * 1e3,
        p.yaw_rad.to_degrees()
    )
}

fn best_json(online: &OnlineSearch, fixed_speed: &str) -> serde_json::Value {
    let h = online.history();
    h.best().map_or(serde_json::Value::Null, |b| {
        json!({
            "index": b.index,
            "candidate": candidate_json(&b.point, fixed_speed),
            "energy_j": b.outcome.energy_j(),
            "cycle_time_s": b.simulated.map(|s| s.cycle_time_s),
        })
    })
}

fn best_text(online: &OnlineSearch) -> String {
    match online.history().best() {
        Some(b) => format!(
            "best so far {:.2} J, candidate {}: {}",
            b.outcome.energy_j().unwrap_or(f64::NAN),
            b.index,
            ps_search::online::describe(&b.point)
        ),
        None => "no feasible result yet".to_owned(),
    }
}

fn print_asked(args: &SearchArgs, online: &OnlineSearch, asked: &Asked, fixed_speed: &str) {
    let state = online.path().display();
    let budget = online.state().settings.budget;
    match asked {
        Asked::Candidate { index, point, again } => {
            if args.json {
                let v = json!({
                    "state": state.to_string(), "done": false, "index": index, "budget": budget,
                    "again": again, "candidate": candidate_json(point, fixed_speed),
                });
                println!("{v}");
            } else if !args.quiet {
                let again = if *again { " (asked before, still pending)" } else { "" };
                println!(
                    "candidate {index} of at most {budget}{again}, pending in {state}:\n{}",
                    candidate_text(point, fixed_speed)
                );
                println!("run it on the robot, then the same command with --tell {state} --energy J [--cycle-time S] (or --infeasible REASON) in place of --ask");
            }
        }
        Asked::Done { reason } => {
            if args.json {
                let v = json!({
                    "state": state.to_string(), "done": true, "reason": reason,
                    "told": online.state().told.len(), "best": best_json(online, fixed_speed),
                });
                println!("{v}");
            } else if !args.quiet {
                println!("done: {reason}; {}", best_text(online));
            }
        }
    }
}

fn print_told(args: &SearchArgs, online: &OnlineSearch, told: &Evaluation, fixed_speed: &str) {
    let state = online.path().display();
    let n = online.state().told.len();
    let budget = online.state().settings.budget;
    if args.json {
        let v = json!({
            "state": state.to_string(), "index": told.index, "outcome": told.outcome,
            "told": n, "budget": budget, "best": best_json(online, fixed_speed),
        });
        println!("{v}");
    } else if !args.quiet {
        let what = match &told.outcome {
            ps_search::Outcome::Feasible { energy_j, .. } => format!("{energy_j:.2} J"),
            ps_search::Outcome::Infeasible { detail, .. } => format!("infeasible ({detail})"),
        };
        println!(
            "recorded candidate {}: {what} ({n} of at most {budget} told); {}",
            told.index,
            best_text(online)
        );
    }
}
