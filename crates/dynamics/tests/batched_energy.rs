//! `EnergyWorkspace::push_samples` (inverse dynamics and drive model of several samples at once)
//! gives the results of `push` sample by sample: every sample's outputs and the summary within
//! [`BATCHED_MAX_REL`] (the batches take vectorised sines, cosines and friction signs, within a
//! few ulp of libm's), the error of the first failing sample exactly.

use ps_dynamics::*;
use ps_model::{load_urdf, Drives, Robot, Tool, UrdfOptions};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use std::path::PathBuf;

fn bundled() -> (Robot, Drives) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let robot = load_urdf(&root.join("robots/irb1600/irb1600_10_12.urdf"), &UrdfOptions::default()).unwrap();
    let d = Drives::load(&root.join("robots/irb1600/irb1600_10_12.drives.toml"), &robot).unwrap();
    (robot, d)
}

/// `n` random states at 4 ms (row-major), some at rest.
fn random_trajectory(n: usize, seed: u64) -> JointTrajectory {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut value = |rest: bool| if rest { 0.0 } else { rng.random_range(-2.5..2.5) };
    let mut tr = JointTrajectory {
        dof: 6,
        t: (0..n).map(|k| k as f64 * 0.004).collect(),
        ..Default::default()
    };
    for k in 0..n {
        let rest = k % 7 == 3;
        tr.q.extend((0..6).map(|_| value(false)));
        tr.qd.extend((0..6).map(|_| value(rest)));
        tr.qdd.extend((0..6).map(|_| value(rest)));
    }
    tr
}

/// The most an output of `push_samples` differs from `push`'s, relative to 1 plus the largest
/// magnitude of its group (the sample's torques, motor torques, axis powers; its total power and
/// energy; a vector of the summary): a value near zero is a sum of larger terms, whose rounding
/// sets its error. Measured over the random trajectories below: at most 7.0e-15.
const BATCHED_MAX_REL: f64 = 1e-13;

/// Every output of every sample in groups (see [`BATCHED_MAX_REL`]), and the summary's groups or
/// the error's text.
#[derive(Debug)]
struct Run {
    samples: Vec<Vec<Vec<f64>>>,
    result: Result<Vec<Vec<f64>>, String>,
}

fn groups(k: usize, o: &SampleOutput) -> Vec<Vec<f64>> {
    vec![
        vec![k as f64],
        vec![o.p_total, o.energy],
        o.tau.clone(),
        o.tau_motor.clone(),
        o.p_axis.clone(),
    ]
}

fn summary_groups(s: Result<EnergySummary, DynamicsError>) -> Result<Vec<Vec<f64>>, String> {
    s.map(|s| {
        vec![
            vec![s.samples as f64, s.duration_s],
            vec![s.energy_j, s.peak_power_w, s.mean_power_w, s.standby_energy_j],
            s.energy_axis_j,
            s.rms_torque_nm,
            s.peak_motor_torque_nm,
            s.rms_motor_torque_nm,
        ]
    })
    .map_err(|e| format!("{e:?}"))
}

/// The largest difference of two runs' values relative to their groups' scales; panics when
/// their shapes or error texts differ.
fn max_rel_difference(got: &Run, want: &Run) -> f64 {
    let compare = |a: &[Vec<f64>], b: &[Vec<f64>]| -> f64 {
        assert_eq!(a.len(), b.len());
        let mut worst: f64 = 0.0;
        for (ga, gb) in a.iter().zip(b) {
            assert_eq!(ga.len(), gb.len());
            let scale = 1.0 + gb.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (x, y) in ga.iter().zip(gb) {
                assert!(x.is_finite() && y.is_finite(), "{x} vs {y}");
                worst = worst.max((x - y).abs() / scale);
            }
        }
        worst
    };
    assert_eq!(got.samples.len(), want.samples.len(), "samples seen");
    let mut worst = got
        .samples
        .iter()
        .zip(&want.samples)
        .fold(0.0f64, |m, (a, b)| m.max(compare(a, b)));
    match (&got.result, &want.result) {
        (Ok(a), Ok(b)) => worst = worst.max(compare(a, b)),
        (a, b) => assert_eq!(a, b),
    }
    worst
}

fn one_by_one(model: &DynamicsModel, power: &PowerModel, tr: &JointTrajectory) -> Run {
    let mut ws = EnergyWorkspace::new(model);
    let mut samples = Vec::new();
    for k in 0..tr.len() {
        let (q, qd, qdd) = tr.sample(k);
        ws.push(model, power, tr.t[k], q, qd, qdd);
        if ws.failure().is_some() {
            break;
        }
        samples.push(groups(k, &ws.out));
    }
    Run {
        samples,
        result: summary_groups(ws.summary(power)),
    }
}

fn batched(model: &DynamicsModel, power: &PowerModel, tr: &JointTrajectory) -> Run {
    let mut ws = EnergyWorkspace::new(model);
    let mut samples = Vec::new();
    ws.push_samples(
        model,
        power,
        tr.len(),
        |k| {
            let (q, qd, qdd) = tr.sample(k);
            (tr.t[k], q, qd, qdd)
        },
        |k, o| samples.push(groups(k, o)),
    );
    Run {
        samples,
        result: summary_groups(ws.summary(power)),
    }
}

#[test]
fn batched_samples_agree_with_one_sample_at_a_time() {
    let (robot, drives) = bundled();
    let model = DynamicsModel::new(&robot, Some(&Tool::bundled_default()));
    let mut worst: f64 = 0.0;
    for regen in [Regen::DcBus, Regen::None, Regen::Full] {
        for power in [PowerModel::new(Some(&drives), regen), PowerModel::new(None, regen)] {
            // Lengths around the lane count (`LANES`): partial batches at the end.
            for n in [0, 1, 3, 4, 5, 7, 8, 9, 11, 16, 17, 250] {
                let tr = random_trajectory(n, n as u64);
                let expected = one_by_one(&model, &power, &tr);
                assert_eq!(expected.samples.len(), n);
                assert!(expected.result.is_ok(), "{:?}", expected.result);
                let d = max_rel_difference(&batched(&model, &power, &tr), &expected);
                assert!(d <= BATCHED_MAX_REL, "{n} samples, {regen}: {d:e}");
                worst = worst.max(d);
            }
        }
    }
    eprintln!("push_samples within {worst:.2e} of push (relative)");
}

#[test]
fn the_first_failing_sample_is_the_same_error_and_ends_the_samples() {
    let (robot, drives) = bundled();
    let model = DynamicsModel::new(&robot, None);
    let power = PowerModel::new(Some(&drives), Regen::DcBus);
    // A NaN velocity inside a batch (sample 6; batches of LANES samples), then an infinite one after it.
    let mut tr = random_trajectory(20, 5);
    tr.qd[6 * 6 + 2] = f64::NAN;
    tr.qd[9 * 6 + 1] = f64::INFINITY;
    let expected = one_by_one(&model, &power, &tr);
    assert_eq!(expected.samples.len(), 6);
    let text = expected.result.as_ref().unwrap_err();
    assert!(text.contains("sample: 6"), "{text}");
    assert!(max_rel_difference(&batched(&model, &power, &tr), &expected) <= BATCHED_MAX_REL);
}

#[test]
fn a_sample_of_the_wrong_length_is_the_same_shape_error() {
    let (robot, drives) = bundled();
    let model = DynamicsModel::new(&robot, None);
    let power = PowerModel::new(Some(&drives), Regen::DcBus);
    let tr = random_trajectory(12, 9);
    let short = [0.0; 5];
    let mut ws = EnergyWorkspace::new(&model);
    let mut seen = Vec::new();
    ws.push_samples(
        &model,
        &power,
        tr.len(),
        |k| {
            let (q, qd, qdd) = tr.sample(k);
            (tr.t[k], q, if k == 5 { &short[..] } else { qd }, qdd)
        },
        |k, _| seen.push(k),
    );
    assert_eq!(seen, [0, 1, 2, 3, 4]);
    let e = ws.summary(&power).unwrap_err();
    assert_eq!(e.to_string(), "qd has 5 values, the model 6 joints");
}

/// Every number of a summary as bits (or the error's text), and the last sample's outputs.
fn summary_bits(ws: &EnergyWorkspace, power: &PowerModel) -> (Result<Vec<u64>, String>, Vec<u64>) {
    let summary = ws.summary(power).map_err(|e| format!("{e:?}")).map(|s| {
        let mut v = vec![
            s.samples as f64,
            s.duration_s,
            s.energy_j,
            s.peak_power_w,
            s.mean_power_w,
            s.standby_energy_j,
        ];
        for g in [
            &s.energy_axis_j,
            &s.rms_torque_nm,
            &s.peak_motor_torque_nm,
            &s.rms_motor_torque_nm,
        ] {
            v.extend(g);
        }
        v.iter().map(|x| x.to_bits()).collect()
    });
    let o = &ws.out;
    let mut last = vec![o.p_total, o.energy];
    last.extend(o.tau.iter().chain(&o.tau_motor).chain(&o.p_axis));
    (summary, last.iter().map(|x| x.to_bits()).collect())
}

/// `integrate_samples` (the integration of full batches on the lanes) against `push_samples`
/// (sample by sample): the same summary and the same last outputs bit for bit, under every
/// regeneration policy, with and without drives, at lengths around the lane count, with a
/// non-finite value inside a batch or in the last partial one, and with torques so large that
/// their squares' integrals overflow (the failure found sample by sample, as `push_samples` does).
#[test]
fn integrating_on_the_lanes_gives_the_summary_of_push_samples_bit_for_bit() {
    let (robot, drives) = bundled();
    let model = DynamicsModel::new(&robot, Some(&Tool::bundled_default()));
    let run = |power: &PowerModel, tr: &JointTrajectory, each: bool| {
        let mut ws = EnergyWorkspace::new(&model);
        // A used workspace: reset must clear what the lanes integrate.
        for _ in 0..2 {
            ws.reset();
            let sample = |k: usize| {
                let (q, qd, qdd) = tr.sample(k);
                (tr.t[k], q, qd, qdd)
            };
            if each {
                ws.push_samples(&model, power, tr.len(), sample, |_, _| {});
            } else {
                ws.integrate_samples(&model, power, tr.len(), sample);
            }
        }
        summary_bits(&ws, power)
    };
    let mut cases = 0;
    for regen in [Regen::DcBus, Regen::None, Regen::Full, Regen::DcLink] {
        let powers = [
            PowerModel::try_new(Some(&drives), regen).unwrap(),
            PowerModel::new(None, regen),
        ];
        for power in &powers {
            for n in [0, 1, 7, 8, 9, 15, 16, 17, 24, 250, 803] {
                for variant in 0..4 {
                    let mut tr = random_trajectory(n, (n * 4 + variant) as u64);
                    // Uneven time steps, as the planner's last sample has.
                    for (k, t) in tr.t.iter_mut().enumerate() {
                        *t += 1e-4 * ((k * 7919) % 13) as f64;
                    }
                    match variant {
                        1 if n > 12 => tr.qd[11 * 6 + 3] = f64::NAN,
                        2 if n > 2 => tr.qdd[(n - 2) * 6] = f64::INFINITY,
                        3 if n > 20 => (20..n).for_each(|k| tr.qdd[k * 6 + 1] = 1e160),
                        _ => {}
                    }
                    let want = run(power, &tr, true);
                    let got = run(power, &tr, false);
                    assert_eq!(
                        got,
                        want,
                        "{regen}, drives {}, {n} samples, variant {variant}",
                        power.has_drives()
                    );
                    cases += usize::from(want.0.is_err());
                }
            }
        }
    }
    // The failing variants did fail (the comparison covered the failure path).
    assert!(cases >= 40, "{cases} failing cases");
}
