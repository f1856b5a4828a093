//! Side branches driven by `<mimic>` (balancing cylinders, pistons) move with their chain joint in
//! every collision check and in the allowed-pair sampling: their collision bodies' poses against
//! hand chain products of the URDF numbers, on a small fixture and on ROS-Industrial's IRB 6640.

mod common;

use common::*;
use ps_collision::*;
use ps_kinematics::Chain;
use ps_model::math::axis_angle_matrix;
use ps_model::{load_urdf, BranchParent, Pose, Robot, UrdfOptions};

fn mimic_branch() -> Robot {
    load_urdf(
        &repo().join("tests/fixtures/mimic_branch/mimic_branch.urdf"),
        &UrdfOptions::default(),
    )
    .unwrap()
}

fn irb6640() -> Robot {
    let fixtures = repo().join("tests/fixtures/ros_industrial");
    load_urdf(
        &fixtures.join("abb_irb6640_support/urdf/irb6640_185_280.urdf"),
        &UrdfOptions {
            package_paths: vec![fixtures],
            ..UrdfOptions::default()
        },
    )
    .unwrap()
}

fn translation(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_translation([x, y, z].into())
}

fn rotation(axis: [f64; 3], angle: f64) -> Pose {
    Pose::new(axis_angle_matrix(&axis.into(), angle), [0.0; 3].into())
}

const Y: [f64; 3] = [0.0, 1.0, 0.0];
const Z: [f64; 3] = [0.0, 0.0, 1.0];
/// Two chain products of the same numbers agree to rounding.
const POSE_TOLERANCE: f64 = 1e-12;

fn assert_pose_eq(got: &Pose, want: &Pose, what: &str) {
    let dr = (got.rotation - want.rotation).abs().max();
    let dt = (got.translation - want.translation).norm();
    assert!(
        dr < POSE_TOLERANCE && dt < POSE_TOLERANCE,
        "{what}: got {got:?}, want {want:?}"
    );
}

/// Poses the model at `q` and returns each named body's frame in the base frame.
fn frames(m: &CollisionModel, robot: &Robot, q: &[f64], names: &[&str]) -> Vec<Pose> {
    let mut d = m.new_data();
    m.check(&Chain::new(robot), q, &mut d).unwrap();
    names
        .iter()
        .map(|n| m.body_frame_in_base(&d, m.body_index(n).unwrap_or_else(|| panic!("no body {n}"))))
        .collect()
}

/// The fixture's arm follows q_arm = -0.5 q2 + 0.1 and its rod q_rod = 2 q_arm (a mimic of a
/// mimic): their boxes' poses at several joint values equal the hand chain product.
#[test]
fn mimic_driven_boxes_follow_the_chain_joint() {
    let r = mimic_branch();
    assert_eq!(r.side_branches.len(), 2);
    let (arm, rod) = (&r.side_branches[0], &r.side_branches[1]);
    assert_eq!((arm.driver, arm.multiplier, arm.offset), (1, -0.5, 0.1));
    assert_eq!(arm.parent, BranchParent::Body(1));
    assert_eq!((rod.driver, rod.multiplier, rod.offset), (1, -1.0, 0.2));
    assert_eq!(rod.parent, BranchParent::Branch(0));
    let m = CollisionModel::new(&r, None, &Cell::empty(), &[], 0.0).unwrap();
    let arm_box = m.body_index("link_arm").unwrap();
    let rod_box = m.body_index("link_rod").unwrap();
    for q in [[0.0, 0.0], [0.4, -1.5], [-1.1, 0.7], [2.5, 1.5]] {
        let (q1, q2) = (q[0], q[1]);
        let link_1 = translation(0.0, 0.0, 0.5).compose(&rotation(Z, q1));
        let arm_frame = link_1
            .compose(&translation(-0.2, 0.0, 0.1))
            .compose(&rotation(Y, -0.5 * q2 + 0.1));
        let rod_frame = arm_frame
            .compose(&translation(0.0, 0.0, 0.4))
            .compose(&rotation(Y, 2.0 * (-0.5 * q2 + 0.1)));
        let got = frames(&m, &r, &q, &["link_arm", "link_rod"]);
        assert_pose_eq(&got[0], &arm_frame, &format!("link_arm frame at {q:?}"));
        assert_pose_eq(&got[1], &rod_frame, &format!("link_rod frame at {q:?}"));
        // The boxes themselves: centre 0.2 m (arm) and 0.1 m (rod) along the branch's z.
        let arm_centre = got[0].compose(&m.bodies[arm_box].shapes[0].shape_in_body).translation;
        let theta = -0.5 * q2 + 0.1;
        let by_hand = [
            (-0.2 + 0.2 * theta.sin()) * q1.cos(),
            (-0.2 + 0.2 * theta.sin()) * q1.sin(),
            0.5 + 0.1 + 0.2 * theta.cos(),
        ];
        assert!(
            (arm_centre - nalgebra::Vector3::from(by_hand)).norm() < POSE_TOLERANCE,
            "{q:?}"
        );
        let rod_centre = got[1].compose(&m.bodies[rod_box].shapes[0].shape_in_body).translation;
        let along = |a: f64, l: f64| [l * a.sin(), l * a.cos()];
        let [x1, z1] = along(theta, 0.4);
        let [x2, z2] = along(3.0 * theta, 0.1);
        let rod_by_hand = [(-0.2 + x1 + x2) * q1.cos(), (-0.2 + x1 + x2) * q1.sin(), 0.6 + z1 + z2];
        assert!(
            (rod_centre - nalgebra::Vector3::from(rod_by_hand)).norm() < POSE_TOLERANCE,
            "{q:?}"
        );
    }
}

/// The check sees the moved geometry: at joint_2 = -1.5 rad the arm tilts into link_2 (which is
/// not its neighbour: the arm hangs from link_1), at 0 and +1.5 rad it is clear. Kept at its zero
/// position, the arm would touch link_2 nowhere.
#[test]
fn the_check_and_the_pair_sampling_see_the_moved_branch() {
    let r = mimic_branch();
    let m = CollisionModel::new(&r, None, &Cell::empty(), &[], 0.0).unwrap();
    assert!(m
        .disabled
        .iter()
        .any(|p| p.a == "link_1" && p.b == "link_arm" && p.reason == "adjacent"));
    assert!(m
        .disabled
        .iter()
        .any(|p| p.a == "link_arm" && p.b == "link_rod" && p.reason == "adjacent"));
    let chain = Chain::new(&r);
    let contact = |q2: f64| {
        let mut d = m.new_data();
        m.check(&chain, &[0.3, q2], &mut d).unwrap().map(|c| m.describe(&c))
    };
    assert_eq!(contact(-1.5).as_deref(), Some("link_2 x link_arm"));
    assert_eq!(contact(0.0), None);
    assert_eq!(contact(1.5), None);
    // The motion margin does not bound a branch turning about its own joint: the sweep never
    // clears a stretch of such a robot's motion (checked at every sample instead), even one
    // that is clear.
    assert!(!m.sweepable());
    let mut d = m.new_data();
    chain.body_poses(&[0.3, 0.0], &mut d.body_in_base).unwrap();
    m.pose_side_branches(&[0.3, 0.0], &mut d).unwrap();
    assert!(!m.clear_within(&mut d, &[0.0, 0.0]));
    // Nor does the sweep along a sampled motion: it hands back every sample, even standing still.
    let qs = vec![vec![0.3, 0.0]; 4];
    let flat = qs.concat();
    m.sweep_begin(&flat, &mut d).unwrap();
    for k in 0..4 {
        assert_eq!(m.sweep_next(&chain, k, &flat, &mut d).unwrap(), k);
    }
    assert_eq!(m.sweep_next(&chain, 4, &flat, &mut d).unwrap(), 4);
    // The sampled allowed pairs: link_arm x link_2 is sometimes in contact, so it stays checked.
    let allowed = sample_allowed_pairs(&r, 0.0, MIN_ALLOWED_PAIR_SAMPLES).unwrap();
    let named = |p: &DisabledPair, a: &str, b: &str| (p.a == a && p.b == b) || (p.a == b && p.b == a);
    assert!(!allowed.iter().any(|p| named(p, "link_arm", "link_2")), "{allowed:?}");
}

/// A robot without side branches: the frames of its bodies are the FK body frames.
#[test]
fn a_chain_without_side_branches_poses_its_bodies_as_fk() {
    let r = robot();
    assert!(r.side_branches.is_empty());
    let m = CollisionModel::new(&r, None, &Cell::empty(), &[], 0.0).unwrap();
    assert!(m.sweepable());
    let q = [0.3, -0.2, 0.4, 1.0, -0.5, 2.0];
    let mut body_in_base = vec![Pose::IDENTITY; 7];
    Chain::new(&r).body_poses(&q, &mut body_in_base).unwrap();
    let mut d = m.new_data();
    m.check(&Chain::new(&r), &q, &mut d).unwrap();
    for (i, b) in m.bodies.iter().enumerate() {
        assert_pose_eq(&m.body_frame_in_base(&d, i), &body_in_base[b.frame], &b.name);
    }
}

/// The IRB 6640's balancing cylinder (on link_1, q = -0.25 q2) and piston (on link_2,
/// q = -1.25 q2) as collision bodies of their own, posed as the URDF's chain product says.
#[test]
fn the_irb6640_cylinder_and_piston_follow_joint_2() {
    let r = irb6640();
    let names: Vec<&str> = r.side_branches.iter().map(|s| s.joint_name.as_str()).collect();
    assert_eq!(names, ["joint_cylinder", "joint_piston"]);
    let m = CollisionModel::new(&r, None, &Cell::empty(), &[], 0.0).unwrap();
    for q in [
        [0.0; 6],
        [0.3, 0.5, -0.2, 1.0, 0.4, -2.0],
        [-1.7, -0.9, 0.6, 0.0, -1.0, 0.5],
    ] {
        let (q1, q2) = (q[0], q[1]);
        let link_1 = translation(0.0, 0.0, 0.780).compose(&rotation(Z, q1));
        let cylinder = link_1
            .compose(&translation(-0.3647, 0.0, -0.1455))
            .compose(&rotation(Y, -0.25 * q2));
        let link_2 = link_1.compose(&translation(0.320, 0.0, 0.0)).compose(&rotation(Y, q2));
        let piston = link_2
            .compose(&translation(-0.22, 0.0, -0.0672))
            .compose(&rotation(Y, -1.25 * q2));
        let got = frames(&m, &r, &q, &["link_cylinder", "link_piston", "link_2"]);
        assert_pose_eq(&got[0], &cylinder, &format!("link_cylinder at {q:?}"));
        assert_pose_eq(&got[1], &piston, &format!("link_piston at {q:?}"));
        assert_pose_eq(&got[2], &link_2, &format!("link_2 at {q:?}"));
        // The two halves of the balancer telescope: they keep one orientation.
        assert!((got[0].rotation - got[1].rotation).abs().max() < POSE_TOLERANCE);
    }
}

/// The note names the driving joint and its multiplier, and sizes the error of lumping the
/// branch's mass at its zero position: 10 kg at 0.2 m from the axis, the branch turning up to
/// 0.85 rad (joint_2 at -1.5 rad: 0.75 + 0.1), so a chord of 2 × 0.2 × sin(0.425) = 0.165 m.
#[test]
fn the_notes_say_what_drives_the_branches_and_what_lumping_costs() {
    let r = irb6640();
    assert!(
        r.notes
            .iter()
            .any(|n| n.contains("joint 'joint_cylinder'") && n.contains("driven by joint_2 (x -0.25)")),
        "{:?}",
        r.notes
    );
    assert!(
        r.notes
            .iter()
            .any(|n| n.contains("joint 'joint_piston'") && n.contains("driven by joint_2 (x -1.25)")),
        "{:?}",
        r.notes
    );
    let r = mimic_branch();
    let arm = r.notes.iter().find(|n| n.contains("joint 'joint_arm'")).unwrap();
    assert!(arm.contains("driven by joint_2 (x -0.5, + 0.1)"), "{arm}");
    assert!(
        arm.contains("10.0 kg") && arm.contains("0.165 m") && arm.contains("16.2 N·m"),
        "{arm}"
    );
    let rod = r.notes.iter().find(|n| n.contains("joint 'joint_rod'")).unwrap();
    assert!(rod.contains("driven by joint_2 (x -1, + 0.2)"), "{rod}");
    // The mass stays in link_1 at the branch's zero position (COM 0.2 m above the arm's joint).
    let link_1 = &r.bodies[1].inertial;
    assert_eq!(link_1.mass, 10.0);
    assert!((link_1.com - nalgebra::Vector3::new(-0.2, 0.0, 0.3)).norm() < POSE_TOLERANCE);
}
