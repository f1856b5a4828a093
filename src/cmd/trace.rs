//! `placement-scan trace`: the time series of one placement (TCP, joints, torques, power, energy).

use super::common::{CliError, CliResult, SinglePlacementArgs};
use super::energy::{print_summary, summary_json};
use clap::Args;
use ps_scan::export::{trace_columns, trace_rows, write_csv};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct TraceArgs {
    #[command(flatten)]
    pub job: SinglePlacementArgs,
    /// Write the time series to this CSV: t, x, y, z (TCP in base, m), v_tcp (m/s), then the
    /// columns of the energy command.
    #[arg(long, value_name = "trace.csv")]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &TraceArgs) -> CliResult {
    let scenario = args.job.scenario()?;
    let wobj = args.job.placement.wobj_in_base()?;
    let (summary, rows) = trace_rows(&scenario, args.job.placement.config()?, &wobj).map_err(|r| {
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
