//! `placement-scan energy`: torques, motor power and energy of a recorded joint trajectory.

use super::common::{load_payload_setup, CliError, CliResult, PayloadArgs, RobotArgs};
use clap::Args;
use ps_dynamics::export::{energy_columns, push_energy_fields};
use ps_dynamics::{trajectory_energy, DynamicsModel, EnergySummary, JointTrajectory, PowerModel, Regen};
use ps_scan::export::write_csv;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct EnergyArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    #[command(flatten)]
    pub payload: PayloadArgs,
    /// Joint log: CSV with header `t,q1..qN` (s, rad), optionally `qd1..qdN` and `qdd1..qdN`;
    /// missing derivatives come from central differences.
    #[arg(long = "joints-csv", value_name = "LOG.csv")]
    pub joints_csv: PathBuf,
    #[command(flatten)]
    pub power: PowerArgs,
    /// Write the per-sample time series to this CSV (columns in the README).
    #[arg(long, value_name = "OUT.csv")]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Options of the power model.
#[derive(Args, Debug, Clone)]
pub struct PowerArgs {
    /// Regeneration policy: dc-bus (braking axes feed driving ones; net surplus burnt, counts 0),
    /// none (each axis's negative power clipped to 0), full (net surplus returned, counts negative).
    #[arg(long, default_value = "dc-bus", value_name = "POLICY")]
    pub regen: Regen,
    /// Gravity in the robot base frame, GX,GY,GZ in m/s² (a ceiling-mounted robot: 0,0,9.81).
    #[arg(
        long,
        default_value = "0,0,-9.81",
        value_name = "GX,GY,GZ",
        allow_hyphen_values = true
    )]
    pub gravity: String,
}

impl PowerArgs {
    pub fn gravity_in_base(&self) -> Result<nalgebra::Vector3<f64>, CliError> {
        let g = crate::units::parse_numbers(&self.gravity, 3, "--gravity").map_err(CliError::usage)?;
        let v = nalgebra::Vector3::new(g[0], g[1], g[2]);
        if v.norm() > 100.0 {
            return Err(CliError::usage(format!(
                "--gravity: |g| = {:.2} m/s² is absurd; give m/s² (9.81 on Earth)",
                v.norm()
            )));
        }
        Ok(v)
    }
}

fn csv_error(path: &Path, line: u64, problem: String, fix: &str) -> CliError {
    ps_model::InputError::new(
        path,
        if line > 0 {
            format!("line {line}")
        } else {
            String::new()
        },
        problem,
        fix,
    )
    .into()
}

/// Reads `t,q1..qN[,qd1..qdN[,qdd1..qdN]]`, checking names, counts, numbers and time order.
pub fn read_joint_csv(path: &Path, dof: usize) -> Result<JointTrajectory, CliError> {
    let text = ps_model::error::read_text(path, "the joint log")?;
    let mut reader = csv::ReaderBuilder::new()
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| {
            csv_error(
                path,
                1,
                format!("cannot read the header: {e}"),
                "the first line must name the columns",
            )
        })?
        .iter()
        .map(str::to_string)
        .collect();
    let col = |name: &str| header.iter().position(|h| h == name);
    let known: Vec<String> = std::iter::once("t".to_string())
        .chain(
            ["q", "qd", "qdd"]
                .iter()
                .flat_map(|p| (1..=dof).map(move |i| format!("{p}{i}"))),
        )
        .collect();
    if let Some(unknown) = header.iter().find(|h| !known.contains(h)) {
        return Err(csv_error(
            path,
            1,
            format!("unknown column '{unknown}' (the robot has {dof} joints)"),
            "use the columns t, q1..qN, optionally qd1..qdN and qdd1..qdN",
        ));
    }
    let need = |name: String| {
        col(&name).ok_or_else(|| {
            csv_error(
                path,
                1,
                format!("missing column '{name}'"),
                "the header must have t and q1..qN (rad), one column per robot joint",
            )
        })
    };
    let t_col = need("t".into())?;
    let q_cols: Vec<usize> = (1..=dof).map(|i| need(format!("q{i}"))).collect::<Result<_, _>>()?;
    let optional = |p: &str| -> Result<Option<Vec<usize>>, CliError> {
        let found: Vec<Option<usize>> = (1..=dof).map(|i| col(&format!("{p}{i}"))).collect();
        if found.iter().all(Option::is_none) {
            Ok(None)
        } else if let Some(i) = found.iter().position(Option::is_none) {
            Err(csv_error(
                path,
                1,
                format!("missing column '{p}{}'", i + 1),
                &format!("give all of {p}1..{p}{dof} or none"),
            ))
        } else {
            Ok(Some(found.into_iter().flatten().collect()))
        }
    };
    let qd_cols = optional("qd")?;
    let qdd_cols = optional("qdd")?;
    let mut tr = JointTrajectory {
        dof,
        ..Default::default()
    };
    for rec in reader.records() {
        let rec = rec.map_err(|e| csv_error(path, 0, format!("cannot read a row: {e}"), "check the CSV's quoting"))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.len() != header.len() {
            return Err(csv_error(
                path,
                line,
                format!("{} fields, the header has {}", rec.len(), header.len()),
                "give every row one value per column",
            ));
        }
        let num = |c: usize| -> Result<f64, CliError> {
            match rec[c].parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(csv_error(
                    path,
                    line,
                    format!("column '{}': '{}' is not a finite number", header[c], &rec[c]),
                    "write finite numbers in SI units (s, rad, rad/s, rad/s²)",
                )),
            }
        };
        let t = num(t_col)?;
        if let Some(&prev) = tr.t.last() {
            if t <= prev {
                return Err(csv_error(
                    path,
                    line,
                    format!("time {t} s does not increase (previous row: {prev} s)"),
                    "sort the rows by time and remove duplicate time stamps",
                ));
            }
        }
        tr.t.push(t);
        for &c in &q_cols {
            tr.q.push(num(c)?);
        }
        if let Some(cols) = &qd_cols {
            for &c in cols {
                tr.qd.push(num(c)?);
            }
        }
        if let Some(cols) = &qdd_cols {
            for &c in cols {
                tr.qdd.push(num(c)?);
            }
        }
    }
    if tr.len() < 3 {
        return Err(csv_error(
            path,
            0,
            format!("{} samples; at least 3 are needed", tr.len()),
            "log the whole motion, one row per controller sample",
        ));
    }
    match (qd_cols.is_some(), qdd_cols.is_some()) {
        (true, true) => {}
        (false, _) => {
            let given_qdd = std::mem::take(&mut tr.qdd);
            tr.differentiate();
            if qdd_cols.is_some() {
                tr.qdd = given_qdd;
            }
        }
        (true, false) => {
            // Accelerations from the given velocities (the same central differences, one order up).
            let mut v = JointTrajectory {
                dof,
                t: tr.t.clone(),
                q: tr.qd.clone(),
                ..Default::default()
            };
            v.differentiate();
            tr.qdd = v.qd;
        }
    }
    Ok(tr)
}

pub fn summary_json(s: &EnergySummary, power: &PowerModel) -> serde_json::Value {
    serde_json::json!({
        "energy_j": s.energy_j,
        "energy_axis_j": s.energy_axis_j,
        "duration_s": s.duration_s,
        "peak_power_w": s.peak_power_w,
        "mean_power_w": s.mean_power_w,
        "rms_torque_nm": s.rms_torque_nm,
        "peak_motor_torque_nm": s.peak_motor_torque_nm,
        "rms_motor_torque_nm": s.rms_motor_torque_nm,
        "peak_motor_torque_fraction_of_peak": ratings(power, s, |i| power.torque_ratings(i).map(|r| s.peak_motor_torque_nm[i] / r.1)),
        "rms_motor_torque_fraction_of_rated": ratings(power, s, |i| power.torque_ratings(i).map(|r| s.rms_motor_torque_nm[i] / r.0)),
        "standby_energy_j": s.standby_energy_j,
        "samples": s.samples,
        "regen": power.regen.to_string(),
        "power_model": power.describe(),
    })
}

fn ratings(power: &PowerModel, s: &EnergySummary, f: impl Fn(usize) -> Option<f64>) -> serde_json::Value {
    if power.has_drives() {
        serde_json::json!((0..s.energy_axis_j.len())
            .map(|i| f(i).unwrap_or(f64::NAN))
            .collect::<Vec<_>>())
    } else {
        serde_json::Value::Null
    }
}

pub fn print_summary(s: &EnergySummary, power: &PowerModel) {
    println!("power model      {} (regen: {})", power.describe(), power.regen);
    println!("duration         {:.4} s ({} samples)", s.duration_s, s.samples);
    println!("motor energy     {:.3} J", s.energy_j);
    println!("peak / mean      {:.1} W / {:.1} W", s.peak_power_w, s.mean_power_w);
    if power.standby_power_w > 0.0 {
        println!("standby energy   {:.3} J (not included above)", s.standby_energy_j);
    }
    println!(
        "axis  energy_J    rms_tau_Nm  peak_motor_Nm{}",
        if power.has_drives() {
            "  peak/peak_rating  rms/rated"
        } else {
            ""
        }
    );
    for i in 0..s.energy_axis_j.len() {
        let mut line = format!(
            "{:>4}  {:>9.3}  {:>10.3}  {:>13.4}",
            i + 1,
            s.energy_axis_j[i],
            s.rms_torque_nm[i],
            s.peak_motor_torque_nm[i]
        );
        if let Some((rated, peak)) = power.torque_ratings(i) {
            line += &format!(
                "  {:>16.3}  {:>9.3}",
                s.peak_motor_torque_nm[i] / peak,
                s.rms_motor_torque_nm[i] / rated
            );
        }
        println!("{line}");
    }
}

pub fn run(args: &EnergyArgs) -> CliResult {
    let setup = load_payload_setup(&args.robot, &args.payload)?;
    let dof = setup.robot.dof();
    let traj = read_joint_csv(&args.joints_csv, dof)?;
    let mut model = DynamicsModel::new(&setup.robot, setup.tool.as_ref());
    model.gravity_in_base = args.power.gravity_in_base()?;
    let power = PowerModel::new(setup.drives.as_ref(), args.power.regen);
    if !power.has_drives() {
        eprintln!("note: no drives file; energies are rigid-body mechanical only");
    }
    let summary = match &args.out {
        None => trajectory_energy(&model, &power, &traj, |_, _| {}),
        Some(path) => {
            let mut rows: Vec<Vec<String>> = Vec::with_capacity(traj.len());
            let s = trajectory_energy(&model, &power, &traj, |k, out| {
                let (q, qd, qdd) = traj.sample(k);
                let mut f = vec![format!("{}", traj.t[k])];
                push_energy_fields(q, qd, qdd, out, &mut f);
                rows.push(f);
            });
            write_csv(path, &energy_columns(dof, true), &rows)?;
            s
        }
    };
    if args.json {
        println!("{}", summary_json(&summary, &power));
    } else {
        print_summary(&summary, &power);
    }
    Ok(())
}
