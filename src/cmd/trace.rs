//! `placement-scan trace`: the time series of one placement (TCP, joints, torques, power, energy).

use super::common::{
    single_placement_scenario, CellArgs, CliError, CliResult, MotionArgs, PayloadArgs, PlacementArgs, RobotArgs,
};
use super::energy::{print_summary, summary_json, write_csv, PowerArgs};
use clap::Args;
use ps_dynamics::export::{energy_columns, push_energy_fields};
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

/// Header of trace files.
pub fn trace_columns(dof: usize) -> Vec<String> {
    let mut h: Vec<String> = ["t", "x", "y", "z", "v_tcp"].iter().map(|s| s.to_string()).collect();
    h.extend(energy_columns(dof, false));
    h
}

/// Checks and simulates one placement (its configuration is the scenario's) and returns the
/// summary and the trace rows.
pub fn trace_rows(
    scenario: &ps_scan::Scenario,
    config: ps_kinematics::Config,
    wobj: &ps_model::Pose,
) -> Result<(ps_dynamics::EnergySummary, Vec<Vec<String>>), ps_scan::Rejection> {
    let planner = scenario.planner(config);
    let mut ws = scenario.workspace();
    scenario.check(&planner, wobj, &mut ws)?;
    let mut rows = Vec::new();
    let summary = scenario.energy(&mut ws, |k, m, out| {
        let (q, qd, qdd) = m.sample(k);
        let tcp = scenario.chain.tip_pose(q).compose(&scenario.tcp_in_flange).translation;
        let mut f = vec![
            format!("{}", m.t[k]),
            format!("{}", tcp.x),
            format!("{}", tcp.y),
            format!("{}", tcp.z),
            format!("{}", m.sd[k]),
        ];
        push_energy_fields(q, qd, qdd, out, &mut f);
        rows.push(f);
    });
    Ok((summary, rows))
}

pub fn run(args: &TraceArgs) -> CliResult {
    let scenario = single_placement_scenario(
        &args.robot,
        &args.payload,
        &args.motion,
        &args.placement,
        &args.cell,
        args.power.regen,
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
