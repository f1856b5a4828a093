//! Generated measurement logs, for tests and examples (no measured log is bundled): a placement's
//! cycle simulated with a hidden drive parameter set, repeated with pauses and standby segments,
//! logged as a joint log on the robot clock and as a meter log at the meter's own low rate, with
//! its clock offset and drift, sensor noise and a quantised cumulative energy counter.

use ps_dynamics::{EnergyWorkspace, PowerModel};
use ps_kinematics::Config;
use ps_model::Pose;
use ps_scan::Scenario;
use rand::{Rng, SeedableRng};
use std::fmt::Write;

/// The run that was "logged".
#[derive(Clone, Debug)]
pub struct RunSpec {
    pub wobj_in_base: Pose,
    pub config: Config,
    pub cycles: usize,
    /// Robot at rest (motors on) before the first and after the last cycle (s).
    pub standby_s: f64,
    /// Pause between cycles (s): drawn uniformly in this range, so the run is not periodic.
    pub pause_s: (f64, f64),
    /// Robot clock at the first joint sample (s).
    pub robot_t0_s: f64,
    /// Write every n-th controller sample to the joint log.
    pub joint_log_every: usize,
}

/// The meter and its clock.
#[derive(Clone, Debug)]
pub struct MeterSpec {
    pub period_s: f64,
    /// Meter time minus robot time at robot time 0... precisely: `t_meter = offset_s + (1 + drift) t_robot`.
    pub offset_s: f64,
    pub drift: f64,
    /// Standard deviation of the noise on `power_w` (W).
    pub power_noise_w: f64,
    /// Resolution of the energy counter (Wh).
    pub energy_resolution_wh: f64,
    /// Counter reading before the run (Wh).
    pub energy_start_wh: f64,
    pub write_power: bool,
    pub write_energy: bool,
    /// Meter rows before the joint log starts and after it ends (s of meter time).
    pub margin_s: f64,
}

/// A meter polled at 1.8 Hz with a 2.5 s offset and 300 ppm drift, 2 W noise, a 0.01 Wh counter.
impl Default for MeterSpec {
    fn default() -> Self {
        MeterSpec {
            period_s: 1.0 / 1.8,
            offset_s: 2.5,
            drift: 300e-6,
            power_noise_w: 2.0,
            energy_resolution_wh: 0.01,
            energy_start_wh: 12_345.0,
            write_power: true,
            write_energy: true,
            margin_s: 5.0,
        }
    }
}

/// The two logs, as CSV text, and what the hidden model says.
#[derive(Clone, Debug)]
pub struct SyntheticLogs {
    pub joints_csv: String,
    pub power_csv: String,
    /// Hidden motor energy of one cycle (J, without standby).
    pub cycle_energy_j: f64,
    pub cycle_time_s: f64,
}

/// Simulates `run` with the timing of `scenario` and the power of `hidden` (whose standby power
/// is added at the supply), and logs it with `meter`.
pub fn synthesize(
    scenario: &Scenario,
    hidden: &PowerModel,
    run: &RunSpec,
    meter: &MeterSpec,
    seed: u64,
) -> Result<SyntheticLogs, String> {
    let mut ws = scenario.workspace();
    let planner = scenario.planner(run.config).map_err(|e| e.to_string())?;
    scenario
        .check(&planner, &run.wobj_in_base, &mut ws)
        .map_err(|r| format!("infeasible placement: {}: {}", r.code, r.detail))?;
    scenario
        .settle(run.config, &run.wobj_in_base, &mut ws)
        .map_err(|r| format!("infeasible placement: {}: {}", r.code, r.detail))?;
    let m = &ws.motion;
    let n = m.samples();
    let dof = scenario.setup.robot.dof();
    let dt = scenario.motion.dt;
    let (q_first, q_last) = (m.sample(0).0.to_vec(), m.sample(n - 1).0.to_vec());
    if q_first.iter().zip(&q_last).any(|(a, b)| (a - b).abs() > 1e-6) {
        return Err("the path does not end where it starts: cycles cannot be repeated".into());
    }
    let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
    // The controller samples of the whole run: (q, qd, qdd) per sample.
    let zeros = vec![0.0; dof];
    let mut samples: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = Vec::new();
    let rest = |count: usize, out: &mut Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>| {
        for _ in 0..count {
            out.push((q_first.clone(), zeros.clone(), zeros.clone()));
        }
    };
    rest((run.standby_s / dt).round() as usize, &mut samples);
    for c in 0..run.cycles {
        for k in 0..n {
            let (q, qd, qdd) = m.sample(k);
            samples.push((q.to_vec(), qd.to_vec(), qdd.to_vec()));
        }
        if c + 1 < run.cycles {
            let pause = rng.random_range(run.pause_s.0..=run.pause_s.1);
            rest((pause / dt).round() as usize, &mut samples);
        }
    }
    rest((run.standby_s / dt).round() as usize, &mut samples);
    // Hidden supply energy at every sample.
    let mut ew = EnergyWorkspace::new(&scenario.dynamics);
    let mut energy = Vec::with_capacity(samples.len());
    let mut joints = String::new();
    let _ = write!(joints, "t");
    for i in 1..=dof {
        let _ = write!(joints, ",q{i}");
    }
    joints.push('\n');
    let mut rest_power_w = 0.0;
    for (k, (q, qd, qdd)) in samples.iter().enumerate() {
        let t = run.robot_t0_s + k as f64 * dt;
        ew.push(&scenario.dynamics, hidden, t, q, qd, qdd);
        if let Some(e) = ew.failure() {
            return Err(e.to_string());
        }
        if k == 0 {
            rest_power_w = ew.out.p_total + hidden.standby_power_w;
        }
        // The running energy as a meter counts it (the DC link starts empty at power-on).
        energy.push(ew.out.energy + hidden.standby_power_w * (t - run.robot_t0_s));
        if k % run.joint_log_every.max(1) == 0 || k + 1 == samples.len() {
            let _ = write!(joints, "{t:?}");
            for v in q {
                let _ = write!(joints, ",{v:?}");
            }
            joints.push('\n');
        }
    }
    let t_end = run.robot_t0_s + (samples.len() - 1) as f64 * dt;
    // The hidden energy at any robot time (standby power outside the logged run).
    let energy_at = |t: f64| -> f64 {
        if t <= run.robot_t0_s {
            return rest_power_w * (t - run.robot_t0_s);
        }
        if t >= t_end {
            return energy[energy.len() - 1] + rest_power_w * (t - t_end);
        }
        let x = (t - run.robot_t0_s) / dt;
        let k = (x.floor() as usize).min(energy.len() - 2);
        energy[k] + (x - k as f64) * (energy[k + 1] - energy[k])
    };
    let to_meter = |t: f64| meter.offset_s + (1.0 + meter.drift) * t;
    let to_robot = |tm: f64| (tm - meter.offset_s) / (1.0 + meter.drift);
    let (tm0, tm1) = (
        to_meter(run.robot_t0_s) - meter.margin_s,
        to_meter(t_end) + meter.margin_s,
    );
    let mut power = String::from("t");
    if meter.write_power {
        power += ",power_w";
    }
    if meter.write_energy {
        power += ",energy_wh";
    }
    power.push('\n');
    let rows = ((tm1 - tm0) / meter.period_s).floor() as usize;
    for i in 0..=rows {
        let tm = tm0 + i as f64 * meter.period_s;
        let (a, b) = (to_robot(tm - meter.period_s), to_robot(tm));
        let avg = (energy_at(b) - energy_at(a)) / (b - a);
        let _ = write!(power, "{:.3}", tm);
        if meter.write_power {
            let _ = write!(power, ",{:.2}", avg + meter.power_noise_w * normal(&mut rng));
        }
        if meter.write_energy {
            let wh = meter.energy_start_wh + energy_at(b) / crate::power_log::J_PER_WH;
            let q = (wh / meter.energy_resolution_wh).floor() * meter.energy_resolution_wh;
            let _ = write!(power, ",{q:.4}");
        }
        power.push('\n');
    }
    // One cycle of the hidden model (motor energy, as the scan reports it).
    ew.reset();
    for k in 0..n {
        let (q, qd, qdd) = m.sample(k);
        ew.push(&scenario.dynamics, hidden, m.t[k], q, qd, qdd);
    }
    Ok(SyntheticLogs {
        joints_csv: joints,
        power_csv: power,
        cycle_energy_j: ew.energy_j(hidden),
        cycle_time_s: m.t[n - 1] - m.t[0],
    })
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The text of a drives file with some nominal values changed (ranges kept): `changes` are
/// `(axis index or None for a top-level field, field, new nominal)`. Comments are dropped.
pub fn perturbed_drives_toml(original: &str, changes: &[(Option<usize>, &str, f64)]) -> Result<String, String> {
    let mut table: toml::Table = original.parse().map_err(|e| format!("{e}"))?;
    for &(entry, field, v) in changes {
        let slot = match entry {
            None => table.get_mut(field),
            Some(k) => table
                .get_mut("axis")
                .and_then(|a| a.get_mut(k))
                .and_then(|a| a.get_mut(field)),
        }
        .ok_or_else(|| format!("no field {field} at {entry:?}"))?;
        match slot {
            toml::Value::Table(t) => {
                t.insert("nominal".into(), toml::Value::Float(v));
            }
            other => *other = toml::Value::Float(v),
        }
    }
    toml::to_string(&table).map_err(|e| e.to_string())
}

/// The hidden parameter set of the bundled robot used by the tests and the example under
/// `examples/calibration/`: within the bundled ranges, away from the nominal values, chosen so
/// that the nominal model ranks a 100 mm scan differently (Spearman 0.92 against this set): more
/// cabinet power, an efficient shoulder gear and an inefficient elbow gear, a stiffer axis 1,
/// more viscous wrist axes 4 and 5.
pub const HIDDEN_CHANGES: [(Option<usize>, &str, f64); 8] = [
    (None, "standby_power_w", 210.0),
    (Some(0), "viscous_friction_nm_s_per_rad", 8.0e-4),
    (Some(0), "coulomb_friction_nm", 0.21),
    (Some(0), "gear_efficiency", 0.77),
    (Some(1), "gear_efficiency", 0.91),
    (Some(2), "gear_efficiency", 0.76),
    (Some(3), "viscous_friction_nm_s_per_rad", 1.9e-3),
    (Some(4), "viscous_friction_nm_s_per_rad", 3.0e-3),
];

/// The placements logged by the tests and the example (work-object origin in the base frame, m):
/// four feasible placements of the 100 mm scan far apart (its best, one on the other side of
/// the base, a low far one, one in front at mid height), so that every axis moves in some log.
/// The fourth since the jerk sweeps' fix of 2026-12-12: with the first three alone the elbow's
/// gear efficiency was no longer separable (condition index 32, above the fit's 30).
pub const LOGGED_PLACEMENTS: [[f64; 3]; 4] = [[-0.2, -0.8, 0.5], [0.1, 0.5, 0.6], [0.8, -0.5, 0.1], [0.7, -0.2, 0.5]];
