//! `placement-scan trace`: the time series of one placement (TCP, joints, torques, power, energy).

use super::common::{
    single_placement_scenario, CellArgs, CliError, CliResult, MotionArgs, PayloadArgs, PlacementArgs, RobotArgs,
};
use super::energy::{print_summary, summary_json, PowerArgs};
use clap::Args;
use ps_scan::export::{trace_columns, trace_rows, write_csv};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct TraceArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    #[command(flatten)]
    pub placement: PlacementArgs,
    #[command(flatten)]
    pub motion: MotionArgs,
    #[command(flatten)]
    pub payload: PayloadArgs,
    #[command(flatten)]
    pub power: PowerArgs,
    #[command(flatten)]
    pub cell: CellArgs,
    /// Write the time series to this CSV: t, x, y, z (TCP in base, m), v_tcp (m/s), then the
    /// columns of the energy command.
    #[arg(long, value_name = "trace.csv")]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &TraceArgs) -> CliResult {
    let scenario = single_placement_scenario(
        &args.robot,
        &args.payload,
        &args.motion,
        &args.placement,
        &args.cell,
        &args.power,
    )?;
    let wobj = args.placement.wobj_in_base()?;
    let (summary, rows) = trace_rows(&scenario, args.placement.config()?, &wobj).map_err(|r| {
        CliError::negative(format!(
            "the placement is infeasible ({} check): {}: {}",
            r.stage.name(),
            r.code,
            r.detail
        ))
    })?;
    if let Some(out) = &args.out {
        write_csv(out, &trace_columns(scenario.setup.robot.dof()), &rows)?;
    }
    if args.json {
        let mut v = summary_json(&summary, &scenario.power);
        v["cycle_time_s"] = serde_json::json!(summary.duration_s);
        println!("{v}");
    } else {
        println!(
            "path             {} ({} m)",
            scenario.path_spec.name,
            format_args!("{:.4}", scenario.path.length)
        );
        println!("cycle time       {:.4} s", summary.duration_s);
        print_summary(&summary, &scenario.power);
    }
    Ok(())
}
