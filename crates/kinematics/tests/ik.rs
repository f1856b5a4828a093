use ps_kinematics::{Chain, Config, NumericalIk, OpwSolver};
use ps_model::{load_urdf, Pose, Robot, UrdfOptions};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use std::path::PathBuf;

fn bundled() -> Robot {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf");
    load_urdf(&p, &UrdfOptions::default()).unwrap()
}

fn random_q(rng: &mut SmallRng, robot: &Robot) -> [f64; 6] {
    std::array::from_fn(|i| {
        let j = &robot.joints[i];
        rng.random_range(j.lower..j.upper)
    })
}

#[test]
fn fk_zero_pose_matches_hand_computation() {
    let robot = bundled();
    let chain = Chain::new(&robot);
    let t = chain.tip_pose(&[0.0; 6]).unwrap();
    // x = 0.150 + 0.300 + 0.300 + 0.065, z = 0.4865 + 0.475; tool0's z points along +x.
    assert!((t.translation - nalgebra::Vector3::new(0.815, 0.0, 0.9615)).norm() < 1e-12);
    assert!((t.rotation.column(2) - nalgebra::Vector3::x()).norm() < 1e-12);
}

#[test]
fn derived_opw_parameters_match_the_datasheet() {
    let robot = bundled();
    let s = OpwSolver::from_robot(&robot).unwrap();
    let p = s.params;
    for (got, want) in [
        (p.a1, 0.150),
        (p.a2, 0.0),
        (p.b, 0.0),
        (p.c1, 0.4865),
        (p.c2, 0.475),
        (p.c3, 0.600),
        (p.c4, 0.065),
    ] {
        assert!((got - want).abs() < 1e-12, "{p:?}");
    }
}

#[test]
fn ik_round_trip_and_completeness_on_random_joint_vectors() {
    let robot = bundled();
    let chain = Chain::new(&robot);
    let s = OpwSolver::from_robot(&robot).unwrap();
    let mut rng = SmallRng::seed_from_u64(7);
    let mut out = Default::default();
    let mut total = 0;
    for _ in 0..10_000 {
        let q = random_q(&mut rng, &robot);
        let target = chain.tip_pose(&q).unwrap();
        // Seeded with the generating vector, the multi-turn axes come back on its turn.
        s.solve_all(&target, &q, &mut out);
        assert!(out.len >= 1);
        let mut found = false;
        for sol in out.as_slice() {
            let t = chain.tip_pose(&sol.q).unwrap();
            assert!(
                (t.translation - target.translation).norm() < 1e-9,
                "position error at {q:?}"
            );
            assert!(t.rotation_angle_to(&target) < 1e-9, "rotation error at {q:?}");
            for (i, v) in sol.q.iter().enumerate() {
                assert!(robot.joints[i].within_limits(*v, 1e-12));
            }
            assert_eq!(s.config_of(&sol.q), sol.config, "label of {:?}", sol.q);
            found |= sol.q.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6);
        }
        assert!(found, "generating vector {q:?} not among {:?}", out.as_slice());
        // The one-configuration solver returns exactly the generating vector.
        let one = s.solve_config(&target, s.config_of(&q), &q).unwrap();
        assert!(one.q.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6));
        total += out.len;
    }
    assert!(total > 10_000);
}

#[test]
fn multi_turn_axis_returns_the_turn_nearest_the_seed() {
    let robot = bundled();
    let chain = Chain::new(&robot);
    let s = OpwSolver::from_robot(&robot).unwrap();
    let q = [0.2, 0.1, -0.3, 0.4, 0.8, 5.5]; // axis 6 beyond one turn (limit +-400 deg)
    let target = chain.tip_pose(&q).unwrap();
    let near_zero = s.solve_config(&target, Config::DEFAULT, &[0.0; 6]).unwrap();
    assert!((near_zero.q[5] - (5.5 - 2.0 * std::f64::consts::PI)).abs() < 1e-9);
    let near_seed = s
        .solve_config(&target, Config::DEFAULT, &[0.0, 0.0, 0.0, 0.0, 0.0, 6.0])
        .unwrap();
    assert!((near_seed.q[5] - 5.5).abs() < 1e-9);
}

#[test]
fn singular_poses_give_finite_correct_solutions() {
    let robot = bundled();
    let chain = Chain::new(&robot);
    let s = OpwSolver::from_robot(&robot).unwrap();
    let mut out = Default::default();
    let cases = [
        [0.3, 0.2, -0.4, 0.7, 0.0, -0.5],                        // wrist: q5 = 0
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],                          // wrist at the zero pose
        [0.0, 0.3, -std::f64::consts::FRAC_PI_2, 0.0, 0.4, 0.0], // elbow stretched (forearm along the lower arm)
    ];
    for q in cases {
        let target = chain.tip_pose(&q).unwrap();
        s.solve_all(&target, &q, &mut out);
        assert!(out.len >= 1, "{q:?}");
        for sol in out.as_slice() {
            assert!(sol.q.iter().all(|v| v.is_finite()));
            let t = chain.tip_pose(&sol.q).unwrap();
            assert!((t.translation - target.translation).norm() < 1e-9, "{q:?} -> {sol:?}");
            assert!(t.rotation_angle_to(&target) < 1e-8);
        }
        assert!(
            out.as_slice().iter().any(|s| s.singularity.any()),
            "{q:?} not flagged singular"
        );
    }
    // Shoulder singularity: wrist centre on axis 1 (a1 = 0.15 makes that reachable).
    let p = s.params;
    let wc_z = 1.2;
    let flange = Pose::new(
        nalgebra::Matrix3::identity(),
        nalgebra::Vector3::new(0.0, 0.0, wc_z + p.c4),
    );
    let tip = flange.compose(&s.tip_in_opw_flange);
    s.solve_all(&tip, &[0.5, 0.0, 0.0, 0.0, 0.0, 0.0], &mut out);
    for sol in out.as_slice() {
        assert!(sol.q.iter().all(|v| v.is_finite()));
        let t = chain.tip_pose(&sol.q).unwrap();
        assert!((t.translation - tip.translation).norm() < 1e-9);
    }
    // Unreachable: no solution, no NaN.
    let far = Pose::from_translation(nalgebra::Vector3::new(3.0, 0.0, 0.5));
    s.solve_all(&far, &[0.0; 6], &mut out);
    assert_eq!(out.len, 0);
}

/// An arm whose wrist axes do not intersect (axis 6 offset sideways) is not OPW; the numerical
/// solver still reaches its poses.
#[test]
fn non_opw_arm_goes_through_the_numerical_fallback() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf"),
    )
    .unwrap();
    let text = text.replace(
        "<origin xyz=\"0.065 0 0\" rpy=\"0 0 0\"/>",
        "<origin xyz=\"0.065 0.04 0\" rpy=\"0 0 0\"/>",
    );
    let dir = std::env::temp_dir().join(format!("ps-nonopw-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    std::fs::copy(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/meshes/link_5_collision.stl"),
        dir.join("meshes/link_5_collision.stl"),
    )
    .unwrap();
    let path = dir.join("skewed.urdf");
    std::fs::write(&path, text).unwrap();
    let robot = load_urdf(&path, &UrdfOptions::default()).unwrap();
    assert!(OpwSolver::from_robot(&robot).is_err());
    let chain = Chain::new(&robot);
    let lower: Vec<f64> = robot.joints.iter().map(|j| j.lower).collect();
    let upper: Vec<f64> = robot.joints.iter().map(|j| j.upper).collect();
    let mut rng = SmallRng::seed_from_u64(3);
    let ik = NumericalIk::default();
    for _ in 0..50 {
        let q = random_q(&mut rng, &robot);
        let target = chain.tip_pose(&q).unwrap();
        let seed: Vec<f64> = q.iter().map(|v| v + rng.random_range(-0.2..0.2)).collect();
        let sol = ik
            .solve(&chain, &lower, &upper, &target, &seed)
            .expect("converges from a nearby seed");
        let t = chain.tip_pose(&sol).unwrap();
        assert!((t.translation - target.translation).norm() < 1e-9);
        assert!(t.rotation_angle_to(&target) < 1e-9);
    }
    // An unreachable target fails honestly.
    let far = Pose::from_translation(nalgebra::Vector3::new(3.0, 0.0, 0.5));
    match ik.solve(&chain, &lower, &upper, &far, &[0.0; 6]) {
        Err(ps_kinematics::KinematicsError::NotConverged(err)) => assert!(err.position_error_m > 1.0),
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(dir).ok();
}

/// The geometric Jacobian equals finite differences of FK.
#[test]
fn jacobian_matches_finite_differences() {
    let robot = bundled();
    let chain = Chain::new(&robot);
    let mut rng = SmallRng::seed_from_u64(11);
    let mut bodies = [Pose::IDENTITY; 7];
    let mut cols = [[0.0; 6]; 6];
    for _ in 0..100 {
        let q = random_q(&mut rng, &robot);
        chain.body_poses(&q, &mut bodies).unwrap();
        let tip = chain.tip_pose(&q).unwrap();
        chain.jacobian_columns(&bodies, &tip.translation, &mut cols).unwrap();
        let h = 1e-6;
        for k in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            let (tp, tm) = (chain.tip_pose(&qp).unwrap(), chain.tip_pose(&qm).unwrap());
            let v = (tp.translation - tm.translation) / (2.0 * h);
            let w_skew = (tp.rotation - tm.rotation) / (2.0 * h) * tip.rotation.transpose();
            let w = nalgebra::Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]);
            for i in 0..3 {
                assert!((cols[k][i] - v[i]).abs() < 1e-8);
                assert!((cols[k][3 + i] - w[i]).abs() < 1e-8);
            }
        }
    }
}

/// The kinds of OPW target the lane test mixes: the common geometry and each rare path.
#[derive(Clone, Copy, Debug)]
enum LaneCase {
    Random,
    WristSingular,
    WristNearSingular,
    ElbowStretched,
    HalfTurnAxes,
    OnAxis1,
    NearAxis1,
    OutOfReach,
    NotFinite,
}

/// `prepare_lanes` + `finish_lane` give `solve_opw`'s result to the last bit (joint values,
/// singularity flags, the failure and its value) in every configuration, tracking or not, on
/// random poses mixed with the rare paths (singular wrist and shoulder, stretched elbow, axes at
/// ±180°, out of reach, NaN), in every lane; and most random poses take the lane path.
#[test]
#[cfg(all(target_arch = "x86_64", not(target_feature = "fma")))] // see LANES_GIVE_SCALAR_BITS
#[allow(clippy::needless_range_loop)] // a lane indexes the kinds, the targets and the lanes
fn ik_lanes_give_the_bits_of_the_scalar_solver() {
    use ps_kinematics::{OpwLanes, OPW_LANES};
    use std::f64::consts::PI;
    let robot = bundled();
    let chain = Chain::new(&robot);
    let s = OpwSolver::from_robot(&robot).unwrap();
    let cases = [
        LaneCase::Random,
        LaneCase::WristSingular,
        LaneCase::WristNearSingular,
        LaneCase::ElbowStretched,
        LaneCase::HalfTurnAxes,
        LaneCase::OnAxis1,
        LaneCase::NearAxis1,
        LaneCase::OutOfReach,
        LaneCase::NotFinite,
    ];
    let p = s.params;
    let phi3 = p.a2.atan2(p.c3);
    let to_opw = |tip: &Pose| s.base_in_opw_base().compose(tip).compose(s.opw_flange_in_tip());
    let mut rng = SmallRng::seed_from_u64(11);
    let mut lanes = OpwLanes::default();
    let (mut ready_random, mut random, mut compared) = (0, 0, 0);
    for _ in 0..20_000 {
        let mut kinds = [LaneCase::Random; OPW_LANES];
        for lane in 0..OPW_LANES {
            // Mostly random poses, as on a path; a rare case in about one lane in three.
            if rng.random_bool(0.35) {
                kinds[lane] = cases[rng.random_range(0..cases.len())];
            }
            let mut q = random_q(&mut rng, &robot);
            let target = match kinds[lane] {
                LaneCase::Random => to_opw(&chain.tip_pose(&q).unwrap()),
                LaneCase::WristSingular => {
                    q[4] = 0.0;
                    to_opw(&chain.tip_pose(&q).unwrap())
                }
                LaneCase::WristNearSingular => {
                    q[4] = (s.sign[4] * 1e-10f64.max(rng.random_range(-1e-8..1e-8)) - s.offset[4]) * s.sign[4];
                    to_opw(&chain.tip_pose(&q).unwrap())
                }
                LaneCase::ElbowStretched => {
                    q[2] = (-phi3 - s.offset[2]) * s.sign[2];
                    to_opw(&chain.tip_pose(&q).unwrap())
                }
                LaneCase::HalfTurnAxes => {
                    for axis in [0, 3, 5] {
                        if rng.random_bool(0.5) {
                            let half = if rng.random_bool(0.5) { PI } else { -PI };
                            q[axis] = (half - s.offset[axis]) * s.sign[axis];
                        }
                    }
                    to_opw(&chain.tip_pose(&q).unwrap())
                }
                LaneCase::OnAxis1 | LaneCase::NearAxis1 => {
                    let r = to_opw(&chain.tip_pose(&q).unwrap()).rotation;
                    let x = if matches!(kinds[lane], LaneCase::OnAxis1) {
                        0.0
                    } else {
                        3e-10
                    };
                    let centre = nalgebra::Vector3::new(x, 0.0, rng.random_range(0.8..1.5));
                    Pose::new(r, centre + r.column(2) * p.c4)
                }
                LaneCase::OutOfReach => {
                    let mut t = to_opw(&chain.tip_pose(&q).unwrap());
                    t.translation *= 4.0;
                    t
                }
                LaneCase::NotFinite => {
                    let mut t = to_opw(&chain.tip_pose(&q).unwrap());
                    t.translation.y = f64::NAN;
                    t
                }
            };
            lanes.targets[lane] = target;
        }
        let config = Config::from_index(rng.random_range(0..8));
        s.prepare_lanes(&mut lanes, config);
        for lane in 0..OPW_LANES {
            let seed = random_q(&mut rng, &robot);
            let tracking = rng.random_bool(0.5);
            let scalar = s.solve_opw(&lanes.targets[lane], config, &seed, tracking);
            if let (LaneCase::Random, Ok(sol)) = (kinds[lane], &scalar) {
                // A solution off the singularities: the lane path found it.
                if !sol.singularity.any() {
                    random += 1;
                    ready_random += lanes.ready(lane) as usize;
                }
            }
            let batched = s.finish_lane(&lanes, lane, &seed, tracking);
            match (scalar, batched) {
                (Ok(a), Ok(b)) => {
                    let bits = |q: &[f64; 6]| q.map(f64::to_bits);
                    assert_eq!(bits(&a.q), bits(&b.q), "{:?} lane {lane} {config}", kinds[lane]);
                    assert_eq!((a.config, a.singularity), (b.config, b.singularity));
                }
                (a, b) => assert_eq!(format!("{a:?}"), format!("{b:?}"), "{:?} lane {lane}", kinds[lane]),
            }
            compared += 1;
        }
    }
    assert_eq!(compared, 80_000);
    // An arm with a shoulder offset b takes the scalar path in every lane, with its result.
    let mut offset_arm = s.clone();
    offset_arm.params.b = 0.05;
    offset_arm.prepare_lanes(&mut lanes, Config::DEFAULT);
    for lane in 0..OPW_LANES {
        assert!(!lanes.ready(lane));
        let seed = random_q(&mut rng, &robot);
        let scalar = offset_arm.solve_opw(&lanes.targets[lane], Config::DEFAULT, &seed, true);
        let batched = offset_arm.finish_lane(&lanes, lane, &seed, true);
        assert_eq!(format!("{scalar:?}"), format!("{batched:?}"));
    }
    // Every random pose solved off the singularities went through the lanes.
    assert!(random > 10_000, "{random}");
    assert_eq!(ready_random, random);
}
