#!/usr/bin/env bash
# Evaluates the crate rs-opw-kinematics against our OPW solver on the bundled robot (not part of
# the test suite): FK agreement, IK correctness and completeness on 10,000 random joint vectors,
# and ns per all-solution IK call. Builds a throw-away crate in a temp folder.
#   scripts/eval_rs_opw.sh
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DIR=$(mktemp -d)
mkdir -p "$DIR/src"
cat > "$DIR/Cargo.toml" <<TOML
[package]
name = "opweval"
version = "0.1.0"
edition = "2021"
[dependencies]
rs-opw-kinematics = { version = "3.0", default-features = false }
ps-kinematics = { path = "$ROOT/crates/kinematics" }
ps-model = { path = "$ROOT/crates/model" }
rand = { version = "0.9", features = ["small_rng"] }
TOML
cat > "$DIR/src/main.rs" <<'RS'
use rand::{rngs::SmallRng, Rng, SeedableRng};
use rs_opw_kinematics::glam::{DQuat, DVec3};
use rs_opw_kinematics::kinematic_traits::{Kinematics, Pose};
use rs_opw_kinematics::kinematics_impl::OPWKinematics;
use rs_opw_kinematics::parameters::opw_kinematics::Parameters;
use std::time::Instant;

fn main() {
    let urdf = std::env::args().nth(1).unwrap();
    let robot = ps_model::load_urdf(std::path::Path::new(&urdf), &Default::default()).unwrap();
    let chain = ps_kinematics::Chain::new(&robot);
    let ours = ps_kinematics::OpwSolver::from_robot(&robot).unwrap();
    let theirs = OPWKinematics::new(Parameters::irb1600_6_120());
    let mut rng = SmallRng::seed_from_u64(7);
    let qs: Vec<[f64; 6]> =
        (0..10000).map(|_| std::array::from_fn(|i| rng.random_range(robot.joints[i].lower..robot.joints[i].upper))).collect();
    let to_pose = |p: &ps_model::Pose| {
        let q = p.quaternion_wxyz();
        Pose::from_parts(DVec3::new(p.translation.x, p.translation.y, p.translation.z), DQuat::from_xyzw(q[1], q[2], q[3], q[0]))
    };
    let fk_err = qs.iter().take(1000).map(|q| {
        let (a, b) = (chain.tip_pose(q), theirs.forward(q));
        (DVec3::new(a.translation.x, a.translation.y, a.translation.z) - b.translation).length()
    }).fold(0.0, f64::max);
    println!("FK, rs-opw-kinematics irb1600_6_120 preset vs our URDF: max {fk_err:.3e} m");
    let poses: Vec<ps_model::Pose> = qs.iter().map(|q| chain.tip_pose(q)).collect();
    let (mut worst_pos, mut worst_rot, mut missing, mut total) = (0.0f64, 0.0f64, 0, 0);
    for (q, p) in qs.iter().zip(&poses) {
        let sols = theirs.inverse(&to_pose(p));
        total += sols.len();
        let mut found = false;
        for s in &sols {
            let t = chain.tip_pose(s);
            worst_pos = worst_pos.max((t.translation - p.translation).norm());
            worst_rot = worst_rot.max(t.rotation_angle_to(p));
            found |= s.iter().zip(q).all(|(a, b)| {
                let x = (a - b).rem_euclid(std::f64::consts::TAU);
                x < 1e-6 || x > std::f64::consts::TAU - 1e-6
            });
        }
        missing += usize::from(!found);
    }
    println!("rs-opw-kinematics IK: {total} solutions (no joint limits) for 10000 poses, worst {worst_pos:.2e} m / {worst_rot:.2e} rad, generator missing {missing} times");
    let their_poses: Vec<Pose> = poses.iter().map(to_pose).collect();
    let mut sink = 0usize;
    let t = Instant::now();
    for _ in 0..10 { for p in &their_poses { sink += theirs.inverse(p).len(); } }
    let ns_theirs = t.elapsed().as_nanos() as f64 / 100000.0;
    let mut out = ps_kinematics::IkSolutions::default();
    let t = Instant::now();
    for _ in 0..10 { for p in &poses { ours.solve_all(p, &[0.0; 6], &mut out); sink += out.len; } }
    let ns_ours = t.elapsed().as_nanos() as f64 / 100000.0;
    println!("all-solution IK: rs-opw-kinematics {ns_theirs:.0} ns/call, placement-scan {ns_ours:.0} ns/call (with limits) [{sink}]");
}
RS
(cd "$DIR" && cargo run --release --quiet -- "$ROOT/robots/irb1600/irb1600_10_12.urdf")
rm -rf "$DIR"
