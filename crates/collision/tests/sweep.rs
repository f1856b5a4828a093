//! The sweep along a sampled motion (`sweep_begin` / `sweep_next`, then the two-stage check at
//! each sample it returns) against the two-stage check at every sample: the same first sample in
//! contact and the same contact, on random joint paths of the bundled robot with its tool in a
//! cell with a floor and a table, including adversarial ones: a floor raised so that the path
//! grazes it at exactly one sample by 1e-7 m (or misses it by 1e-7 m), sudden jumps between
//! samples, a robot standing still, and paths of zero, one and two samples.

mod common;

use common::*;
use ps_collision::*;
use ps_kinematics::Chain;
use ps_model::Robot;
use rand::{rngs::SmallRng, Rng, SeedableRng};

/// The first sample in contact and its contact, checking every sample; and the number checked.
fn every_sample(m: &CollisionModel, chain: &Chain, qs: &[Vec<f64>], d: &mut CollisionData) -> Option<(usize, Contact)> {
    qs.iter()
        .enumerate()
        .find_map(|(k, q)| m.check(chain, q, d).unwrap().map(|c| (k, c)))
}

/// The same through the sweep: only the samples it returns are checked.
fn swept(
    m: &CollisionModel,
    chain: &Chain,
    qs: &[Vec<f64>],
    d: &mut CollisionData,
) -> (Option<(usize, Contact)>, usize) {
    let flat = qs.concat();
    m.sweep_begin(&flat, d).unwrap();
    let (mut k, mut checked) = (0, 0);
    loop {
        k = m.sweep_next(chain, k, &flat, d).unwrap();
        if k >= qs.len() {
            return (None, checked);
        }
        checked += 1;
        if let Some(c) = m.check(chain, &qs[k], d).unwrap() {
            return (Some((k, c)), checked);
        }
        k += 1;
    }
}

/// A smooth random joint path of `n` samples: each joint on a sine of random amplitude and
/// frequency, steps of up to about 0.03 rad a sample (a fast robot at 4 ms).
fn random_path(r: &Robot, rng: &mut SmallRng, n: usize) -> Vec<Vec<f64>> {
    let joints: Vec<(f64, f64, f64, f64)> = r
        .joints
        .iter()
        .map(|j| {
            let mid = rng.random_range(j.lower.max(-2.5)..j.upper.min(2.5));
            (
                mid,
                rng.random_range(0.0..1.2),
                rng.random_range(0.002..0.03),
                rng.random_range(0.0..6.3),
            )
        })
        .collect();
    (0..n)
        .map(|k| {
            joints
                .iter()
                .map(|&(mid, amp, w, phase)| mid + amp * (w * k as f64 + phase).sin())
                .collect()
        })
        .collect()
}

/// Lowest point (base z) over the bodies of a configuration.
fn lowest(m: &CollisionModel, chain: &Chain, q: &[f64], d: &mut CollisionData) -> f64 {
    chain.body_poses(q, &mut d.body_in_base).unwrap();
    (0..m.bodies.len())
        .filter(|&i| m.bodies[i].frame != 0)
        .map(|i| m.lowest_point(d, i))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_sweep_finds_the_first_contact_of_every_sample_on_random_paths() {
    let r = robot();
    let chain = Chain::new(&r);
    let mut cell = Cell::floor_only();
    cell.obstacles.push(table());
    let m = model(&r, &cell);
    let mut d = m.new_data();
    let mut rng = SmallRng::seed_from_u64(5);
    let (mut collided, mut clear, mut samples, mut checked_clear) = (0, 0, 0, 0);
    for path in 0..300 {
        let n = rng.random_range(0..400);
        let mut qs = random_path(&r, &mut rng, n);
        if path % 10 == 0 && n > 2 {
            // A sudden jump: one step of up to a radian on every joint.
            let at = rng.random_range(1..n);
            let jump: Vec<f64> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
            for q in &mut qs[at..] {
                q.iter_mut().zip(&jump).for_each(|(v, j)| *v += j);
            }
        }
        if path % 10 == 1 {
            // Standing still.
            let q0 = qs.first().cloned().unwrap_or_else(|| vec![0.0; 6]);
            qs.iter_mut().for_each(|q| q.clone_from(&q0));
        }
        let want = every_sample(&m, &chain, &qs, &mut d);
        let (got, checked) = swept(&m, &chain, &qs, &mut d);
        assert_eq!(got, want, "path {path} of {n} samples");
        samples += n;
        match want {
            Some(_) => collided += 1,
            None => {
                clear += 1;
                checked_clear += checked;
            }
        }
    }
    eprintln!("{collided} paths in contact, {clear} clear; {checked_clear} samples of the clear ones checked");
    assert!(collided > 50 && clear > 50, "{collided} in contact, {clear} clear");
    // The sweep clears most samples of the clear paths without a check (else it saves nothing).
    assert!(
        checked_clear * 10 < samples,
        "{checked_clear} of {samples} samples checked"
    );
}

/// The floor raised to where the path's lowest point is within 1e-7 m of the clearance at its
/// lowest sample only: below it (contact at exactly that sample) or above it (no contact at all).
/// A sweep that cleared a sample it cannot prove clear finds no contact or a later one.
#[test]
fn the_sweep_sees_a_path_that_grazes_the_floor_at_one_sample() {
    let r = robot();
    let chain = Chain::new(&r);
    let mut m = model(&r, &Cell::floor_only());
    let mut d = m.new_data();
    let mut rng = SmallRng::seed_from_u64(9);
    let (mut grazed, mut missed) = (0, 0);
    for path in 0..200 {
        let n = rng.random_range(3..300);
        let qs = random_path(&r, &mut rng, n);
        let heights: Vec<f64> = qs.iter().map(|q| lowest(&m, &chain, q, &mut d)).collect();
        let (k_low, &low) = heights.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).unwrap();
        for below in [true, false] {
            // Contact iff lowest < floor + clearance.
            let eps = if below { 1e-7 } else { -1e-7 };
            m.floor_z = Some(low - m.clearance + eps);
            let want = every_sample(&m, &chain, &qs, &mut d);
            let (got, _) = swept(&m, &chain, &qs, &mut d);
            assert_eq!(got, want, "path {path}, floor below {below}");
            if below {
                // Another body's self contact or a second low sample can come first.
                if want
                    .as_ref()
                    .is_some_and(|(k, c)| *k == k_low && matches!(c, Contact::Floor(_)))
                {
                    grazed += 1;
                }
            } else if want.is_none() {
                missed += 1;
            }
        }
    }
    eprintln!("{grazed} grazing contacts, {missed} near misses");
    assert!(grazed > 50 && missed > 50, "{grazed} grazed, {missed} missed");
}

/// A clear robot standing still needs no check; a configuration of the wrong length is an error.
/// (A robot with side branches gets every sample back: tests/side_branches.rs.)
#[test]
fn a_still_robot_needs_no_check_and_bad_lengths_are_errors() {
    let r = robot();
    let chain = Chain::new(&r);
    let m = model(&r, &Cell::floor_only());
    assert!(m.sweepable());
    let mut d = m.new_data();
    let qs = vec![vec![0.0; 6]; 5];
    let flat = qs.concat();
    m.sweep_begin(&flat, &mut d).unwrap();
    // Standing still and clear: nothing to check.
    assert_eq!(m.sweep_next(&chain, 0, &flat, &mut d).unwrap(), 5);
    // A configuration of the wrong length is an error, not a panic.
    assert!(m.sweep_begin(&[0.0; 9], &mut d).is_err());
}
