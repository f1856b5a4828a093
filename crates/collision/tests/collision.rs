//! Collision checking on the bundled robot and tool.

mod common;

use common::*;
use ps_collision::*;
use ps_kinematics::{Chain, Config, OpwSolver};
use ps_model::{load_urdf, Pose, Robot, Tool, UrdfOptions};
use rand::{rngs::SmallRng, Rng, SeedableRng};

fn contact(robot: &Robot, m: &CollisionModel, q: &[f64]) -> Option<String> {
    let mut d = m.new_data();
    m.check(&Chain::new(robot), q, &mut d).unwrap().map(|c| m.describe(&c))
}

#[test]
fn a_free_configuration_is_free() {
    let r = robot();
    let m = model(&r, &Cell::floor_only());
    assert_eq!(contact(&r, &m, &[0.0; 6]), None);
    assert_eq!(contact(&r, &m, &[0.5, 0.3, -0.2, 1.0, 1.2, -2.0]), None);
}

#[test]
fn a_folded_arm_collides_with_itself() {
    let r = robot();
    let m = model(&r, &Cell::empty());
    // Axis 3 folded far back (-231 deg): the wrist (a mesh) comes down into the shoulder.
    let c = contact(&r, &m, &[-0.46, 0.08, -4.04, -1.26, 1.35, 0.82]).expect("self-collision");
    assert_eq!(c, "link_1 x link_5");
}

#[test]
fn the_arm_pointing_down_at_a_low_target_hits_the_floor() {
    let r = robot();
    let m = model(&r, &Cell::floor_only());
    let ik = OpwSolver::from_robot(&r).unwrap();
    // Flange 10 cm above the floor, tool pointing straight down: the 20 cm tool reaches below z = 0.
    let flange = Pose::from_position_quaternion([0.8, 0.0, 0.10], [0.0, 0.0, 1.0, 0.0]);
    let q = ik.solve_config(&flange, Config::DEFAULT, &[0.0; 6]).unwrap().q;
    assert_eq!(contact(&r, &m, &q).as_deref(), Some("tool x floor"));
    // Without the floor the same configuration is free.
    assert_eq!(contact(&r, &model(&r, &Cell::empty()), &q), None);
    // A link (cylinder primitive) into the floor: the arm swung far forward and down.
    assert_eq!(
        contact(&r, &m, &[0.0, 1.9, 0.0, 0.0, 1.57, 0.0]).as_deref(),
        Some("link_4 x floor")
    );
}

#[test]
fn a_table_obstacle_blocks_the_arm() {
    let r = robot();
    let mut cell = Cell::floor_only();
    cell.obstacles.push(table());
    let m = model(&r, &cell);
    // At q = 0 the forearm is horizontal at z = 0.9615 m, right under the 0.96..1.0 m table top.
    let c = contact(&r, &m, &[0.0; 6]).expect("table collision");
    assert!(c.ends_with("x table"), "{c}");
    // Turning axis 1 by 90 degrees takes the arm away from it.
    assert_eq!(
        contact(&r, &m, &[std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]),
        None
    );
}

#[test]
fn adjacent_link_contacts_are_not_reported() {
    let r = robot();
    let m = model(&r, &Cell::empty());
    let (l5, l6) = (m.body_index("link_5").unwrap(), m.body_index("link_6").unwrap());
    let mut d = m.new_data();
    Chain::new(&r).body_poses(&[0.0; 6], &mut d.body_in_base).unwrap();
    assert!(
        m.pair_in_contact(&d, l5, l6),
        "the wrist and the flange touch by construction"
    );
    assert!(!m.pairs.contains(&(l5, l6)));
    assert!(m
        .disabled
        .iter()
        .any(|p| p.a == "link_5" && p.b == "link_6" && p.reason == "adjacent"));
    assert_eq!(m.check_posed(&[0.0; 6], &mut d).unwrap(), None);
}

/// Random configurations for the two-stage check against the detailed-only one.
const RANDOM_CONFIGURATIONS: usize = 10_000;
/// Multi-turn axes are sampled over one turn each way (rad): further turns repeat the geometry.
const SAMPLED_TURN_RAD: f64 = std::f64::consts::TAU;

/// The two-stage check the scan runs (`check_posed`: cached OBB boxes, bounding spheres, SAT,
/// then the detailed test) gives the same first contact as the detailed test alone on every pair
/// (`check_detailed_only`), on random configurations: the OBB stage never hides a contact.
/// Three models, so that each stage decides many configurations: the scan's own (allowed pairs,
/// floor), every non-adjacent self pair in an empty cell, and every pair with a table and no floor.
#[test]
fn the_cached_obb_stage_gives_the_detailed_answer_on_random_configurations() {
    let r = robot();
    let chain = Chain::new(&r);
    let mut table_cell = Cell::empty();
    table_cell.obstacles.push(table());
    let every_pair = |cell: &Cell| CollisionModel::new(&r, Some(&Tool::bundled_default()), cell, &[], 0.005).unwrap();
    let models = [
        ("scan model (allowed pairs, floor)", model(&r, &Cell::floor_only())),
        ("every self pair, empty cell", every_pair(&Cell::empty())),
        ("every pair, table, no floor", every_pair(&table_cell)),
    ];
    let mut rng = SmallRng::seed_from_u64(99);
    let mut contacts_of_each_kind = [0; 3];
    for (name, m) in &models {
        let (mut cached, mut detailed) = (m.new_data(), m.new_data());
        let (mut floor, mut obstacle, mut self_pair) = (0, 0, 0);
        for _ in 0..RANDOM_CONFIGURATIONS {
            let q: Vec<f64> = r
                .joints
                .iter()
                .map(|j| rng.random_range(j.lower.max(-SAMPLED_TURN_RAD)..j.upper.min(SAMPLED_TURN_RAD)))
                .collect();
            chain.body_poses(&q, &mut cached.body_in_base).unwrap();
            let two_stage = m.check_posed(&q, &mut cached).unwrap();
            let reference = m.check_detailed_only(&chain, &q, &mut detailed).unwrap();
            assert_eq!(
                two_stage.as_ref().map(|c| m.describe(c)),
                reference.as_ref().map(|c| m.describe(c)),
                "{name}: two-stage check differs from the detailed-only one at {q:?}"
            );
            match reference {
                Some(Contact::Floor(_)) => floor += 1,
                Some(Contact::Obstacle(..)) => obstacle += 1,
                Some(Contact::SelfPair(..)) => self_pair += 1,
                None => {}
            }
        }
        let stats = &cached.stats;
        eprintln!(
            "{name}: {RANDOM_CONFIGURATIONS} configurations, contacts: {floor} floor, {obstacle} obstacle, {self_pair} self; OBB stage alone decided {}",
            stats.resolved_by_obb
        );
        assert_eq!(stats.configurations, RANDOM_CONFIGURATIONS as u64);
        // The comparison means something only if both answers occur often and the OBB stage
        // decides on its own often, skipping detailed tests that the reference runs.
        let contacts = floor + obstacle + self_pair;
        assert!(contacts > RANDOM_CONFIGURATIONS / 20, "{name}: {contacts} contacts");
        assert!(
            contacts < RANDOM_CONFIGURATIONS * 19 / 20,
            "{name}: {contacts} contacts"
        );
        assert!(
            stats.resolved_by_obb > RANDOM_CONFIGURATIONS as u64 / 10,
            "{name}: {stats:?}"
        );
        assert!(
            stats.detailed_tests < detailed.stats.detailed_tests / 2,
            "{name}: {stats:?}"
        );
        for (total, n) in contacts_of_each_kind.iter_mut().zip([floor, obstacle, self_pair]) {
            *total += n;
        }
    }
    // Floor, obstacle and self contacts each decided the answer many times.
    assert!(
        contacts_of_each_kind.iter().all(|&n| n > 100),
        "{contacts_of_each_kind:?}"
    );
}

#[test]
fn mesh_and_primitive_links_both_collide() {
    let r = robot();
    let m = model(&r, &Cell::floor_only());
    let l5 = &m.bodies[m.body_index("link_5").unwrap()];
    assert_eq!(
        l5.shapes[0].shape.shape_type(),
        parry3d_f64::shape::ShapeType::ConvexPolyhedron
    );
    let l4 = &m.bodies[m.body_index("link_4").unwrap()];
    assert_eq!(l4.shapes[0].shape.shape_type(), parry3d_f64::shape::ShapeType::Cylinder);
    // The mesh link's OBB encloses its hull: the hull is 0.11 m across in x and z, 0.12 m in y.
    let h = l5.obb.half_extents;
    let mut e = [h.x, h.y, h.z];
    e.sort_by(f64::total_cmp);
    assert!((e[2] - 0.06).abs() < 1e-6, "{h:?}");
}

#[test]
fn allowed_pair_file_matches_a_fresh_sampling() {
    let r = robot();
    let urdf = bundled_urdf();
    let stored = load_allowed_pairs(&allowed_pairs_path(&urdf), &r, CLEARANCE_M).unwrap();
    let fresh = sample_allowed_pairs(&r, CLEARANCE_M, 20_000).unwrap();
    assert_eq!(
        stored,
        fresh,
        "regenerate with: placement-scan collision-pairs {}",
        urdf.display()
    );
}

#[test]
fn irb2400_allowed_pair_file_matches_a_fresh_sampling() {
    // The second bundled robot: ROS-Industrial meshes, no <inertial> needed for collision.
    let urdf = repo().join("robots/irb2400/irb2400.urdf");
    let r = load_urdf(&urdf, &UrdfOptions::default()).unwrap();
    let stored = load_allowed_pairs(&allowed_pairs_path(&urdf), &r, 0.005).unwrap();
    let fresh = sample_allowed_pairs(&r, 0.005, 20_000).unwrap();
    assert_eq!(
        stored,
        fresh,
        "regenerate with: placement-scan collision-pairs {}",
        urdf.display()
    );
}
/// Random joint steps for the motion-margin tests: every joint moves by up to this much (rad).
const MARGIN_TEST_STEP_RAD: f64 = 0.15;

/// Points of body `i`'s shapes (support points in 26 directions per shape) in body frame coordinates.
fn body_points(m: &CollisionModel, i: usize) -> Vec<nalgebra::Vector3<f64>> {
    let mut pts = Vec::new();
    for s in &m.bodies[i].shapes {
        for x in -1..=1 {
            for y in -1..=1 {
                for z in -1..=1 {
                    if (x, y, z) != (0, 0, 0) {
                        let d = nalgebra::Vector3::new(x as f64, y as f64, z as f64).normalize();
                        let e = ps_collision::shape::support_extent(s, &d);
                        // The support point itself: the extreme point along d of the shape.
                        let local = s.shape_in_body.rotation.transpose() * d;
                        let sm = s.shape.as_support_map().unwrap();
                        let p = sm.local_support_point(parry3d_f64::math::Vector::new(local.x, local.y, local.z));
                        let p = s.shape_in_body.transform_point(&nalgebra::Vector3::new(p.x, p.y, p.z));
                        assert!((p.dot(&d) - e).abs() < 1e-9);
                        pts.push(p);
                    }
                }
            }
        }
    }
    pts
}

/// The motion margin bounds how far any point of a body really moves between two configurations
/// (in the base frame and relative to each other body), on random configurations and random
/// steps of every joint; and it is not loose by orders of magnitude (the largest real motion
/// reaches a good part of it), so that the sweep that uses it clears most of a path.
#[test]
fn the_motion_margin_bounds_every_points_real_motion() {
    let r = robot();
    let chain = Chain::new(&r);
    let m = model(&r, &Cell::floor_only());
    let points: Vec<_> = (0..m.bodies.len()).map(|i| body_points(&m, i)).collect();
    let mut rng = SmallRng::seed_from_u64(7);
    let (mut poses_a, mut poses_b) = (vec![Pose::IDENTITY; 7], vec![Pose::IDENTITY; 7]);
    let mut tightest: f64 = 0.0;
    for _ in 0..2_000 {
        let q: Vec<f64> = r
            .joints
            .iter()
            .map(|j| rng.random_range(j.lower.max(-3.0)..j.upper.min(3.0)))
            .collect();
        let dq: Vec<f64> = q
            .iter()
            .map(|_| rng.random_range(-MARGIN_TEST_STEP_RAD..MARGIN_TEST_STEP_RAD))
            .collect();
        let q2: Vec<f64> = q.iter().zip(&dq).map(|(a, d)| a + d).collect();
        let dq_abs: Vec<f64> = dq.iter().map(|d| d.abs()).collect();
        chain.body_poses(&q, &mut poses_a).unwrap();
        chain.body_poses(&q2, &mut poses_b).unwrap();
        for (i, b) in m.bodies.iter().enumerate() {
            for relative_to in std::iter::once(None).chain((0..m.bodies.len()).map(Some)) {
                // Relative motion is bounded for bodies further along the chain than the reference.
                if relative_to.is_some_and(|k| m.bodies[k].frame > b.frame) {
                    continue;
                }
                let bound = m.motion_margin(i, relative_to, &dq_abs);
                let frame = |poses: &[Pose]| relative_to.map_or(Pose::IDENTITY, |k| poses[m.bodies[k].frame]);
                let (ra, rb) = (frame(&poses_a).inverse(), frame(&poses_b).inverse());
                let moved = points[i]
                    .iter()
                    .map(|p| {
                        let pa = ra.transform_point(&poses_a[b.frame].transform_point(p));
                        let pb = rb.transform_point(&poses_b[b.frame].transform_point(p));
                        (pa - pb).norm()
                    })
                    .fold(0.0, f64::max);
                assert!(
                    moved <= bound + 1e-12,
                    "body {} relative to {relative_to:?}: moved {moved} m, bound {bound} m at q {q:?}, dq {dq:?}",
                    b.name
                );
                if bound > 1e-3 {
                    tightest = tightest.max(moved / bound);
                }
            }
        }
    }
    assert!(
        tightest > 0.3,
        "the bound is never approached: largest real/bound {tightest}"
    );
}

/// `clear_within` never clears a configuration near which a contact lies: for random
/// configurations and random joint steps, whenever the two-stage check finds a contact at the
/// stepped configuration, the check at the original one with the step's excursions is not
/// clear. Each of floor, obstacle and self contacts occurs many times, and many configurations
/// are cleared, so both answers are exercised.
#[test]
fn clear_within_never_clears_a_contact_within_the_motion() {
    let r = robot();
    let chain = Chain::new(&r);
    let mut cell = Cell::floor_only();
    cell.obstacles.push(table());
    let m = model(&r, &cell);
    let (mut at, mut moved) = (m.new_data(), m.new_data());
    let mut rng = SmallRng::seed_from_u64(11);
    let (mut contacts, mut cleared) = ([0usize; 3], 0);
    for _ in 0..RANDOM_CONFIGURATIONS {
        let q: Vec<f64> = r
            .joints
            .iter()
            .map(|j| rng.random_range(j.lower.max(-SAMPLED_TURN_RAD)..j.upper.min(SAMPLED_TURN_RAD)))
            .collect();
        let step = rng.random_range(0.0..MARGIN_TEST_STEP_RAD);
        let dq: Vec<f64> = q.iter().map(|_| rng.random_range(-step..=step)).collect();
        let q2: Vec<f64> = q.iter().zip(&dq).map(|(a, d)| a + d).collect();
        let dq_abs: Vec<f64> = dq.iter().map(|d| d.abs()).collect();
        chain.body_poses(&q, &mut at.body_in_base).unwrap();
        let clear = m.clear_within(&mut at, &dq_abs);
        // Zero motion: exactly the two-stage check's answer.
        let none_at_q = m.check_posed(&q, &mut at).unwrap().is_none();
        assert_eq!(m.clear_within(&mut at, &[0.0; 6]), none_at_q, "at {q:?}");
        match m.check(&chain, &q2, &mut moved).unwrap() {
            Some(c) => {
                assert!(
                    !clear,
                    "contact {} at {q2:?}, cleared from {q:?} with {dq_abs:?}",
                    m.describe(&c)
                );
                contacts[match c {
                    Contact::Floor(_) => 0,
                    Contact::Obstacle(..) => 1,
                    Contact::SelfPair(..) => 2,
                }] += 1;
            }
            None => cleared += usize::from(clear),
        }
    }
    eprintln!("contacts (floor, obstacle, self) {contacts:?}, cleared {cleared}");
    assert!(contacts.iter().all(|&n| n > 100), "{contacts:?}");
    assert!(cleared > RANDOM_CONFIGURATIONS / 10, "{cleared}");
}
