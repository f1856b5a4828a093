//! Controller-like timing on the bundled robot, checked at the controller samples: no joint
//! speed, joint acceleration or motor torque limit is exceeded (full limits), the path jerk stays
//! under its limit everywhere (also where a joint acceleration limit starts or stops binding),
//! and the torque steps between samples follow from the bounded jerk.

use ps_motion::{Speed, SpeedPolicy};
use ps_scan::{Scene, SceneConfig};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Placements of the ISO cube: the golden best and worst of the 100 mm scan, a mid-workspace
/// one, and the torque tests' one.
const PLACEMENTS: [[f64; 3]; 4] = [
    [-0.2, -0.8, 0.5],
    [-0.3, 0.7, 0.1],
    [0.7, -0.2, 0.5],
    [-0.26, -0.82, 0.54],
];

/// The bundled drives with every motor's peak torque at `share` of the bundled value (rated at
/// half of that).
fn weak_drives(dir: &Path, share: f64) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("robots/irb1600/irb1600_10_12.drives.toml")).unwrap();
    let scaled: Vec<String> = text
        .lines()
        .map(|l| {
            for (key, s) in [("peak_torque_nm", share), ("rated_torque_nm", 0.5 * share)] {
                if let Some(rest) = l.strip_prefix(&format!("{key} = ")) {
                    let v: f64 = rest.split_whitespace().next().unwrap().parse().unwrap();
                    return format!("{key} = {}", v * s);
                }
            }
            l.to_string()
        })
        .collect();
    let p = dir.join("weak.drives.toml");
    std::fs::write(&p, scaled.join("\n")).unwrap();
    p
}

/// What the samples of one timed placement reach.
#[derive(Debug)]
struct Reached {
    cycle_s: f64,
    /// Highest |qd| / speed limit, |qdd| / acceleration limit, |motor torque| / peak over axes.
    speed: f64,
    acceleration: f64,
    torque: f64,
    /// Highest |d³s/dt³| from the samples (m/s³).
    path_jerk: f64,
    /// Highest change of a rigid-body joint torque between samples (N·m).
    torque_step_nm: f64,
    /// The bound on that change a path jerk of at most J allows: with the joint torque
    /// `τ = A(s) s̈ + r` (A = M(q) q'(s) the torque per unit path acceleration, r the velocity and
    /// gravity terms), a step is at most `max|A| J dt` plus the largest step of `r` and of
    /// `s̈ ΔA` (both independent of how fast s̈ changes).
    torque_step_bound_nm: f64,
}

/// The samples of the placement `at`, or the reason it is infeasible.
fn try_reach(drives: Option<&Path>, speed: Speed, jerk: f64, at: [f64; 3]) -> Result<Reached, ps_scan::Rejection> {
    let mut c = SceneConfig::new(repo().join("robots/irb1600/irb1600_10_12.urdf"));
    if let Some(d) = drives {
        c.drives = ps_model::DrivesChoice::File(d.to_path_buf());
    }
    c.speeds = vec![speed];
    c.motion.tcp_jerk_m_s3 = jerk;
    c.motion.torque_policy = SpeedPolicy::SlowDown;
    let scene = Scene::load(&c).unwrap();
    let sc = &scene.scenarios[0];
    let planner = sc.planner(ps_kinematics::Config::DEFAULT).unwrap();
    let mut ws = sc.workspace();
    let wobj = ps_motion::work_object_pose(at, 0.0);
    sc.check(&planner, &wobj, &mut ws)?;
    sc.settle(ps_kinematics::Config::DEFAULT, &wobj, &mut ws)?;
    let drives = sc.setup.drives.as_ref().unwrap();
    let (speed_limit, acc_limit): (Vec<f64>, Vec<f64>) = sc
        .setup
        .robot
        .joints
        .iter()
        .zip(&drives.axis)
        .map(|(j, a)| (j.speed_limit, a.acceleration_limit_rad_s2))
        .unzip();
    let m = &ws.motion;
    let (mut speed, mut acceleration) = (0.0f64, 0.0f64);
    for k in 0..m.samples() {
        let (_, qd, qdd) = m.sample(k);
        for i in 0..qd.len() {
            speed = speed.max(qd[i].abs() / speed_limit[i]);
            acceleration = acceleration.max(qdd[i].abs() / acc_limit[i]);
        }
    }
    let n = m.samples();
    // Path acceleration at every sample (central differences; zero at the ends).
    let sdd: Vec<f64> = (0..n)
        .map(|k| {
            if k == 0 || k + 1 == n {
                0.0
            } else {
                (m.sd[k + 1] - m.sd[k - 1]) / (m.t[k + 1] - m.t[k - 1])
            }
        })
        .collect();
    let dof = m.dof();
    let mut data = sc.dynamics.new_data();
    let zero = vec![0.0; dof];
    let no_gravity = nalgebra::Vector3::zeros();
    let (mut torque, mut torque_step_nm) = (0.0f64, 0.0f64);
    let (mut max_a, mut rest_step) = (0.0f64, 0.0f64);
    let mut prev: Option<(Vec<f64>, Vec<f64>, f64)> = None;
    let jerk_dt = jerk.min(1e12) * sc.motion.dt;
    sc.energy(&mut ws, |k, mw, out| {
        for (i, t) in out.tau_motor.iter().enumerate() {
            torque = torque.max(t.abs() / drives.axis[i].peak_torque_nm);
        }
        let (q, qd, _) = mw.sample(k);
        let v = mw.sd[k];
        let mut a = vec![0.0; dof];
        if v > 1e-3 {
            let dq: Vec<f64> = qd.iter().map(|w| w / v).collect();
            ps_dynamics::rnea_with_gravity(&sc.dynamics, &mut data, q, &zero, &dq, &no_gravity, &mut a).unwrap();
        }
        if let Some((p_tau, p_a, p_sdd)) = &prev {
            for i in 0..dof {
                torque_step_nm = torque_step_nm.max((p_tau[i] - out.tau[i]).abs());
                max_a = max_a.max(p_a[i].abs());
                // τ - A s̈ at both samples, and s̈ ΔA: the parts of the step the jerk does not set.
                let (r0, r1) = (p_tau[i] - p_a[i] * p_sdd, out.tau[i] - a[i] * sdd[k]);
                rest_step = rest_step.max((r1 - r0).abs() + (sdd[k] * (a[i] - p_a[i])).abs());
            }
        }
        prev = Some((out.tau.clone(), a, sdd[k]));
    })
    .unwrap();
    let torque_step_bound_nm = max_a * jerk_dt * (1.0 + JERK_SAMPLE_TOLERANCE) + rest_step;
    let m = &ws.motion;
    let acc = &sdd[1..n - 1];
    let path_jerk = (1..acc.len() - 1)
        .map(|i| ((acc[i + 1] - acc[i - 1]) / (m.t[i + 2] - m.t[i])).abs())
        .fold(0.0, f64::max);
    Ok(Reached {
        cycle_s: m.cycle_time(),
        speed,
        acceleration,
        torque,
        path_jerk,
        torque_step_nm,
        torque_step_bound_nm,
    })
}

fn reach(drives: Option<&Path>, speed: Speed, jerk: f64, at: [f64; 3]) -> Reached {
    try_reach(drives, speed, jerk, at).unwrap_or_else(|e| panic!("{at:?} {speed} jerk {jerk} {drives:?}: {e:?}"))
}

/// Numerical tolerance of the sampled path jerk over the limit: the profile has piecewise-constant
/// acceleration between timing nodes (4 mm apart), and the third derivative of the 4 ms samples
/// by central differences sees each node's step of acceleration spread over two samples.
const JERK_SAMPLE_TOLERANCE: f64 = 0.10;

#[test]
fn no_sample_exceeds_a_joint_speed_acceleration_or_torque_limit() {
    let bundled = repo().join("robots/irb1600/irb1600_10_12.drives.toml");
    let dir = tempfile::tempdir().unwrap();
    let weak = weak_drives(dir.path(), 0.2);
    let mut binding = (0.0f64, 0.0f64, 0.0f64);
    let mut weak_feasible = 0;
    for at in PLACEMENTS {
        for (drives, speed) in [(&bundled, Speed::Tcp(1.0)), (&bundled, Speed::Max), (&weak, Speed::Max)] {
            let r = match try_reach(Some(drives), speed, ps_motion::DEFAULT_TCP_JERK_M_S3, at) {
                Ok(r) => r,
                // Motors at a fifth of their peak cannot move the arm at every placement: where
                // gravity alone nearly takes the peak the path speed collapses (too_slow).
                Err(e) if drives == &weak && e.code == "too_slow" => continue,
                Err(e) => panic!("{at:?} {speed}: {e:?}"),
            };
            weak_feasible += usize::from(drives == &weak);
            let what = format!("{at:?} {speed} {}: {r:?}", drives.display());
            assert!(r.speed <= 1.0, "joint speed {what}");
            assert!(r.acceleration <= 1.0, "joint acceleration {what}");
            assert!(r.torque <= 1.0, "motor torque {what}");
            assert!(
                r.path_jerk <= ps_motion::DEFAULT_TCP_JERK_M_S3 * (1.0 + JERK_SAMPLE_TOLERANCE),
                "path jerk {what}"
            );
            binding = (
                binding.0.max(r.speed),
                binding.1.max(r.acceleration),
                binding.2.max(r.torque),
            );
        }
    }
    // Each limit binds somewhere among these cases (else the test could not fail).
    assert!(binding.0 > 0.9 && binding.1 > 0.9 && binding.2 > 0.9, "{binding:?}");
    assert!(weak_feasible >= 2, "{weak_feasible}");
}

#[test]
fn jerk_is_limited_at_every_acceleration_change_and_torque_steps_follow() {
    let bundled = repo().join("robots/irb1600/irb1600_10_12.drives.toml");
    let jerk = ps_motion::DEFAULT_TCP_JERK_M_S3;
    for at in PLACEMENTS {
        let limited = reach(Some(&bundled), Speed::Max, jerk, at);
        let free = reach(Some(&bundled), Speed::Max, f64::INFINITY, at);
        // Without the limit, where the joint acceleration limits bind the path jerk is far above it.
        assert!(free.path_jerk > 5.0 * jerk, "{at:?}: {free:?}");
        assert!(
            limited.path_jerk <= jerk * (1.0 + JERK_SAMPLE_TOLERANCE),
            "{at:?}: {limited:?}"
        );
        // Torque steps: within the bound bounded jerk gives (see `Reached::torque_step_bound_nm`),
        // which the unlimited profile's jumps of s̈ break; and far smaller than those.
        assert!(
            limited.torque_step_nm <= limited.torque_step_bound_nm,
            "{at:?}: {limited:?}"
        );
        let free_bound = reach(Some(&bundled), Speed::Max, jerk, at).torque_step_bound_nm;
        assert!(free.torque_step_nm > free_bound, "{at:?}: {free:?}");
        assert!(
            free.torque_step_nm > 5.0 * limited.torque_step_nm,
            "{at:?}: {free:?} {limited:?}"
        );
        assert!(limited.cycle_s > free.cycle_s);
        eprintln!(
            "{at:?}: jerk {:.1} / {:.1} m/s³, torque step {:.2} (bound {:.2}) / {:.2} N·m, cycle {:.3} / {:.3} s (limited / free)",
            limited.path_jerk, free.path_jerk, limited.torque_step_nm, limited.torque_step_bound_nm, free.torque_step_nm, limited.cycle_s, free.cycle_s
        );
    }
}
