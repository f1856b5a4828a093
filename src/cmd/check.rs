//! `placement-scan check`: is one placement feasible, and if not, why; if so, its energy.

use super::common::{
    single_placement_scenario, CellArgs, CliError, CliResult, MotionArgs, PayloadArgs, PlacementArgs, RobotArgs,
};
use super::energy::{print_summary, summary_json, PowerArgs};
use clap::Args;

#[derive(Args, Debug)]
pub struct CheckArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    #[command(flatten)]
    pub placement: PlacementArgs,
    #[command(flatten)]
    pub motion: MotionArgs,
    #[command(flatten)]
    pub payload: PayloadArgs,
    #[command(flatten)]
    pub cell: CellArgs,
    #[command(flatten)]
    pub power: PowerArgs,
    /// Print the verdict as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &CheckArgs) -> CliResult {
    let scenario = single_placement_scenario(
        &args.robot,
        &args.payload,
        &args.motion,
        &args.placement,
        &args.cell,
        &args.power,
    )?;
    let wobj = args.placement.wobj_in_base()?;
    let config = args.placement.config()?;
    let planner = scenario.planner(config);
    let mut ws = scenario.workspace();
    match scenario.check(&planner, &wobj, &mut ws) {
        Err(r) => {
            if args.json {
                println!(
                    "{}",
                    serde_json::json!({"status": r.code, "stage": r.stage.name(), "detail": r.detail, "config": config.to_string()})
                );
            } else {
                println!("infeasible: {} ({} check)", r.code, r.stage.name());
                println!("  {}", r.detail);
            }
            // The verdict above is the message; exit code 1 says "infeasible".
            Err(CliError::negative(""))
        }
        Ok(()) => {
            let summary = scenario.energy(&mut ws, |_, _, _| {});
            if args.json {
                let mut v = summary_json(&summary, &scenario.power);
                v["status"] = "feasible".into();
                v["config"] = config.to_string().into();
                v["cycle_time_s"] = summary.duration_s.into();
                println!("{v}");
            } else {
                println!("feasible in configuration {config}");
                println!("cycle time       {:.4} s", summary.duration_s);
                print_summary(&summary, &scenario.power);
            }
            Ok(())
        }
    }
}
