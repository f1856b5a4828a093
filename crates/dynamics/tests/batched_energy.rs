//! `EnergyWorkspace::push_samples` (inverse dynamics of several samples at once) gives the results
//! of `push` sample by sample, bit for bit: every sample's outputs, the summary, and the error of
//! the first failing sample.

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

/// Every output of every sample and the summary (or the error), as bits and text.
#[derive(Debug, PartialEq)]
struct Run {
    samples: Vec<Vec<u64>>,
    result: String,
}

fn bits(k: usize, o: &SampleOutput) -> Vec<u64> {
    let mut v = vec![k as u64, o.p_total.to_bits(), o.energy.to_bits()];
    for x in o.tau.iter().chain(&o.tau_motor).chain(&o.p_axis) {
        v.push(x.to_bits());
    }
    v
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
        samples.push(bits(k, &ws.out));
    }
    Run {
        samples,
        result: format!("{:?}", ws.summary(power)),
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
        |k, o| samples.push(bits(k, o)),
    );
    Run {
        samples,
        result: format!("{:?}", ws.summary(power)),
    }
}

#[test]
fn batched_samples_give_the_bits_of_one_sample_at_a_time() {
    let (robot, drives) = bundled();
    let model = DynamicsModel::new(&robot, Some(&Tool::bundled_default()));
    for regen in [Regen::DcBus, Regen::None, Regen::Full] {
        for power in [PowerModel::new(Some(&drives), regen), PowerModel::new(None, regen)] {
            // Lengths around the lane count (`LANES`): partial batches at the end.
            for n in [0, 1, 3, 4, 5, 7, 8, 9, 11, 16, 17, 250] {
                let tr = random_trajectory(n, n as u64);
                let expected = one_by_one(&model, &power, &tr);
                assert_eq!(expected.samples.len(), n);
                assert!(expected.result.starts_with("Ok("), "{}", expected.result);
                assert_eq!(batched(&model, &power, &tr), expected, "{n} samples, {regen}");
            }
        }
    }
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
    assert!(expected.result.contains("sample: 6"), "{}", expected.result);
    assert_eq!(batched(&model, &power, &tr), expected);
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
