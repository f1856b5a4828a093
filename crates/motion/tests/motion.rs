//! Paths, the ISO cube and motion timing on the bundled robot.

use nalgebra::Vector3;
use ps_kinematics::{ArmIk, Chain};
use ps_model::{load_urdf, Drives, Robot, Tool, UrdfOptions};
use ps_motion::*;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

struct Setup {
    robot: Robot,
    ik: ArmIk,
    limits: JointLimits,
    tool: Tool,
}

fn setup() -> Setup {
    let robot = load_urdf(
        &repo().join("robots/irb1600/irb1600_10_12.urdf"),
        &UrdfOptions::default(),
    )
    .unwrap();
    let drives = Drives::load(&repo().join("robots/irb1600/irb1600_10_12.drives.toml"), &robot).unwrap();
    Setup {
        ik: ArmIk::for_robot(&robot),
        limits: JointLimits::new(&robot, Some(&drives)),
        tool: Tool::bundled_default(),
        robot,
    }
}

/// A reachable placement of the ISO cube for the bundled robot.
const AT: [f64; 3] = [0.7, -0.2, 0.5];

fn plan(
    s: &Setup,
    spec: &PathSpec,
    options: MotionOptions,
    at: [f64; 3],
) -> Result<(GeometricPath, MotionWorkspace), PathFailure> {
    let path = GeometricPath::new(spec).unwrap();
    let mut ws = MotionWorkspace::default();
    MotionPlanner::new(&path, &s.ik, &s.limits, &s.tool.tcp_in_flange, options)
        .unwrap()
        .plan(&work_object_pose(at, 0.0), &mut ws)?;
    Ok((path, ws))
}

fn tcp_positions(s: &Setup, ws: &MotionWorkspace) -> Vec<Vector3<f64>> {
    let chain = Chain::new(&s.robot);
    (0..ws.samples())
        .map(|k| {
            chain
                .tip_pose(ws.sample(k).0)
                .unwrap()
                .compose(&s.tool.tcp_in_flange)
                .translation
        })
        .collect()
}

/// The programmed corners of `spec` placed with the work object at `at`.
fn corners_in_base(spec: &PathSpec, at: [f64; 3]) -> Vec<Vector3<f64>> {
    let wobj = work_object_pose(at, 0.0);
    spec.targets
        .iter()
        .map(|t| wobj.transform_point(&t.tcp_in_wobj.translation))
        .collect()
}

/// Distance from `p` to the programmed polyline.
fn distance_to_path(p: &Vector3<f64>, corners: &[Vector3<f64>]) -> f64 {
    corners
        .windows(2)
        .map(|w| distance_to_segment(p, &w[0], &w[1]))
        .fold(f64::INFINITY, f64::min)
}

fn distance_to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.dot(&ab)).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

#[test]
fn iso_cube_geometry_matches_hand_computation() {
    let spec = PathSpec::bundled_iso_cube();
    let names: Vec<&str> = spec.targets.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["E1", "E2", "E3", "E4", "E1"]);
    let e: Vec<Vector3<f64>> = spec.targets.iter().map(|t| t.tcp_in_wobj.translation).collect();
    let l: f64 = 0.5;
    // E1 is the origin; E1-E2 runs 0.8 L along y; E2-E3 rises 0.8 L in x and z (45 degrees).
    assert!(e[0].norm() < 1e-15);
    assert!((e[1] - Vector3::new(0.0, 0.8 * l, 0.0)).norm() < 1e-12);
    assert!((e[2] - Vector3::new(0.8 * l, 0.8 * l, 0.8 * l)).norm() < 1e-12);
    assert!((e[3] - Vector3::new(0.8 * l, 0.0, 0.8 * l)).norm() < 1e-12);
    assert!(((e[1] - e[0]).norm() - 0.4).abs() < 1e-12);
    assert!(((e[2] - e[1]).norm() - 0.4 * 2f64.sqrt()).abs() < 1e-12);
    let incline = (e[2] - e[1]).z.atan2((e[2] - e[1]).x).to_degrees();
    assert!((incline - 45.0).abs() < 1e-12);
    // The inset: 10 % of the plane diagonal (L sqrt 3) at each end, so the rectangle's diagonal
    // E1-E3 is 80 % of it.
    assert!(((e[2] - e[0]).norm() - 0.8 * l * 3f64.sqrt()).abs() < 1e-12);
    // Tool z perpendicular to the plane, pointing into it.
    let z = spec.targets[0].tcp_in_wobj.rotation.column(2).into_owned();
    assert!(z.dot(&(e[1] - e[0])).abs() < 1e-12 && z.dot(&(e[2] - e[1])).abs() < 1e-12);
    assert!((z - Vector3::new(1.0, 0.0, -1.0).normalize()).norm() < 1e-12);
    let path = GeometricPath::new(&spec).unwrap();
    assert!((path.length - 2.0 * (0.4 + 0.4 * 2f64.sqrt())).abs() < 1e-12);
    assert_eq!(path.stops.len(), 5);
}

#[test]
fn sampled_tcp_stays_on_the_path_and_holds_the_programmed_speed() {
    let s = setup();
    let spec = PathSpec::bundled_iso_cube().with_speed(Speed::Tcp(0.5));
    let (path, ws) = plan(&s, &spec, MotionOptions::default(), AT).unwrap();
    let corners = corners_in_base(&spec, AT);
    let tcp = tcp_positions(&s, &ws);
    for p in &tcp {
        let d = distance_to_path(p, &corners);
        assert!(d < 1e-6, "TCP {d:.3e} m off the path");
    }
    // Constant-speed stretches: the speed from positions equals the programmed 0.5 m/s.
    let dt = 0.004;
    let mut checked = 0;
    for k in 1..ws.samples() - 1 {
        if (ws.sd[k - 1] - 0.5).abs() < 1e-9 && (ws.sd[k + 1] - 0.5).abs() < 1e-9 {
            let v = (tcp[k + 1] - tcp[k - 1]).norm() / (2.0 * dt);
            assert!((v - 0.5).abs() < 0.005 * 0.5, "speed {v} at sample {k}");
            checked += 1;
        }
    }
    assert!(checked > 500, "{checked} constant-speed samples");
    // Fine points: the TCP stops at every corner.
    for stop in &path.stops {
        let k = (0..ws.samples())
            .min_by(|&a, &b| (ws.s[a] - stop).abs().total_cmp(&(ws.s[b] - stop).abs()))
            .unwrap();
        assert!(ws.sd[k] < 5.0 * dt, "speed {} m/s at the stop s = {stop}", ws.sd[k]);
    }
    assert_eq!(ws.sd[0], 0.0);
    assert_eq!(*ws.sd.last().unwrap(), 0.0);
}

#[test]
fn zones_blend_within_their_radius() {
    let s = setup();
    let text = r#"
name = "square with z50 corners"
speed = "v500"
zone = "z50"
closed = true
[[target]]
xyz_m = [0.0, 0.0, 0.0]
rpy_deg = [0.0, 180.0, 0.0]
[[target]]
xyz_m = [0.0, 0.3, 0.0]
rpy_deg = [0.0, 180.0, 0.0]
[[target]]
xyz_m = [0.2, 0.3, 0.0]
rpy_deg = [0.0, 180.0, 0.0]
[[target]]
xyz_m = [0.2, 0.0, 0.0]
rpy_deg = [0.0, 180.0, 0.0]
"#;
    let spec = PathSpec::from_toml(Path::new("test.toml"), text).unwrap();
    let at = [0.75, -0.15, 0.4];
    let (path, ws) = plan(&s, &spec, MotionOptions::default(), at).unwrap();
    let corners = corners_in_base(&spec, at);
    let tcp = tcp_positions(&s, &ws);
    let mut in_blend = 0;
    for (k, p) in tcp.iter().enumerate() {
        let d = distance_to_path(p, &corners);
        if path.in_blend(ws.s[k]) {
            in_blend += 1;
            let near = corners.iter().map(|c| (p - c).norm()).fold(f64::INFINITY, f64::min);
            assert!(near <= 0.05 + 1e-9, "blend point {near} m from its corner");
        } else {
            // Joint values between IK-solved nodes are cubic Hermite in s; next to a blend's end
            // (a jump of path curvature) that interpolation is off the line by up to a few µm
            // (5.1 µm measured on 4 mm nodes next to this z50 blend, whose 80 mm need no finer
            // nodes; under 5 µm on 2 mm), a quarter of the 20 µm pose repeatability of the IRB 1600
            // (ISO 9283 RP, data sheet).
            assert!(d < 1e-5, "sample {k} s {} off the path by {d} m", ws.s[k]);
        }
    }
    assert!(in_blend > 0);
    // The TCP keeps moving through blended corners: it stops only at the start and the end.
    assert_eq!(path.stops.len(), 2);
    let mid_min = ws.sd[ws.samples() / 10..ws.samples() * 9 / 10]
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    assert!(mid_min > 0.1, "slowest mid-path speed {mid_min}");
}

#[test]
fn slow_down_respects_joint_speed_and_acceleration_limits() {
    let s = setup();
    let spec = PathSpec::bundled_iso_cube().with_speed(Speed::Max);
    let (_, ws) = plan(&s, &spec, MotionOptions::default(), AT).unwrap();
    let dof = 6;
    let mut max_speed_ratio: f64 = 0.0;
    let mut max_acc_ratio: f64 = 0.0;
    for k in 0..ws.samples() {
        let (_, qd, qdd) = ws.sample(k);
        for i in 0..dof {
            max_speed_ratio = max_speed_ratio.max(qd[i].abs() / s.limits.speed[i]);
            max_acc_ratio = max_acc_ratio.max(qdd[i].abs() / s.limits.acceleration[i]);
        }
    }
    // At vmax some joint limit is active, and none is exceeded.
    assert!(
        max_speed_ratio > 0.9 || max_acc_ratio > 0.9,
        "no limit active: {max_speed_ratio} {max_acc_ratio}"
    );
    assert!(max_speed_ratio <= 1.0, "speed ratio {max_speed_ratio}");
    assert!(max_acc_ratio <= 1.0, "acceleration ratio {max_acc_ratio}");
}

#[test]
fn reject_policy_rejects_what_slow_down_slows() {
    let s = setup();
    // v1500: with jerk-limited transitions the TCP holds v1000 too briefly at AT for a joint to
    // pass its speed limit; at 1.5 m/s axis speeds exceed theirs.
    let spec = PathSpec::bundled_iso_cube().with_speed(Speed::Tcp(1.5));
    let (_, slowed) = plan(&s, &spec, MotionOptions::default(), AT).unwrap();
    let unlimited = plan(
        &s,
        &spec,
        MotionOptions {
            policy: SpeedPolicy::Reject,
            ..Default::default()
        },
        AT,
    );
    match unlimited {
        Err(PathFailure::JointSpeed { axis, value, limit, .. }) => {
            assert!(value > limit);
            assert_eq!(limit, s.limits.speed[axis]);
        }
        other => panic!("expected a joint-speed rejection, got {other:?}"),
    }
    // A slow placement passes both ways with the same timing.
    let slow = spec.with_speed(Speed::Tcp(0.1));
    let (_, a) = plan(&s, &slow, MotionOptions::default(), AT).unwrap();
    let (_, b) = plan(
        &s,
        &slow,
        MotionOptions {
            policy: SpeedPolicy::Reject,
            ..Default::default()
        },
        AT,
    )
    .unwrap();
    assert_eq!(a.cycle_time(), b.cycle_time());
    // Slow-down slowed the TCP exactly where the joint speed limit binds: the fastest joint runs
    // close to its limit and never past it.
    let peak = (0..slowed.samples())
        .flat_map(|k| {
            let qd = slowed.sample(k).1;
            qd.iter()
                .zip(&s.limits.speed)
                .map(|(v, l)| v.abs() / l)
                .collect::<Vec<_>>()
        })
        .fold(0.0, f64::max);
    assert!(peak > 0.9 && peak <= 1.0, "joint speed / limit {peak}");
}

#[test]
fn unreachable_and_joint_limit_reasons_name_the_point() {
    let s = setup();
    let spec = PathSpec::bundled_iso_cube();
    match plan(&s, &spec, MotionOptions::default(), [2.5, 0.0, 0.5]) {
        Err(PathFailure::Unreachable { point: 0, .. }) => {}
        other => panic!("{other:?}"),
    }
    match plan(&s, &spec, MotionOptions::default(), [0.6, 0.0, 0.3]) {
        Err(f @ PathFailure::JointLimit { axis: 2, .. }) => assert!(f.detail().contains("axis 3")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn path_file_typos_get_clear_errors() {
    let cases = [
        ("name = \"x\"\nspeeed = \"v100\"\n", "unknown field `speeed`"),
        ("name = \"x\"\n[[target]]\nxyz_m = [0,0,0]\nquat_wxyz = [1,1,0,0]\n[[target]]\nxyz_m = [0.1,0,0]\nrpy_deg=[0,0,0]\n", "target[0].quat_wxyz"),
        ("name = \"x\"\n[[target]]\nxyz_m = [0,0,0]\nrpy_deg=[0,0,0]\nzone = \"z-5\"\n[[target]]\nxyz_m = [0.1,0,0]\nrpy_deg=[0,0,0]\n", "target[0].zone"),
        ("name = \"x\"\n[[target]]\nxyz_m = [0,0,0]\nrpy_deg=[0,0,0]\nmove = \"spline\"\n", "target[0].move"),
        ("name = \"x\"\n[iso9283_cube]\nedge_m = 0.5\nplane = \"diagonal\"\n", "plane"),
        ("name = \"x\"\n[[target]]\nxyz_m = [0,0,0]\nrpy_deg=[0,0,0]\n", "at least 2"),
    ];
    for (text, needle) in cases {
        let e = PathSpec::from_toml(Path::new("bad.toml"), text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.toml") && e.contains(needle), "'{needle}' not in: {e}");
        assert!(e.contains("fix:"), "{e}");
    }
    let e = PathSpec::from_toml(Path::new("bad.toml"), "name = \"x\"\nspeeed = \"v100\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2"), "{e}");
}

#[test]
fn speeds_and_zones_parse() {
    assert_eq!(Speed::parse("v1000").unwrap(), Speed::Tcp(1.0));
    assert_eq!(Speed::parse("250").unwrap(), Speed::Tcp(0.25));
    assert_eq!(Speed::parse("vmax").unwrap(), Speed::Max);
    assert!(Speed::parse("v-3").is_err());
    assert_eq!(Zone::parse("z10").unwrap(), Zone::Radius(0.01));
    assert_eq!(Zone::parse("fine").unwrap(), Zone::Fine);
}

fn max_tcp_jerk(ws: &MotionWorkspace) -> f64 {
    let n = ws.samples();
    let h = |k: usize| ws.t[k + 1] - ws.t[k - 1];
    let acc: Vec<f64> = (1..n - 1).map(|k| (ws.sd[k + 1] - ws.sd[k - 1]) / h(k)).collect();
    (1..acc.len() - 1)
        .map(|i| ((acc[i + 1] - acc[i - 1]) / h(i + 1)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn ramps_to_and_from_stops_are_jerk_limited() {
    let s = setup();
    let spec = PathSpec::bundled_iso_cube().with_speed(Speed::Tcp(0.5));
    // Gentle TCP limits, so that no joint acceleration limit cuts into the ramps (where one does,
    // the transition is acceleration-limited only, as documented).
    let gentle = MotionOptions {
        tcp_acceleration_m_s2: 2.0,
        tcp_jerk_m_s3: 20.0,
        ..Default::default()
    };
    let (_, limited) = plan(&s, &spec, gentle.clone(), AT).unwrap();
    let (_, unlimited) = plan(
        &s,
        &spec,
        MotionOptions {
            tcp_jerk_m_s3: f64::INFINITY,
            ..gentle
        },
        AT,
    )
    .unwrap();
    let (jl, ju) = (max_tcp_jerk(&limited), max_tcp_jerk(&unlimited));
    // Sampled at 4 ms from a profile with piecewise-constant acceleration between timing nodes:
    // allow 60 % for the discretisation of the numerical third derivative.
    assert!(jl <= 1.6 * 20.0, "jerk-limited profile reaches {jl} m/s³");
    assert!(ju > 5.0 * 20.0, "the trapezoidal profile has jerk {ju} m/s³");
    // The S-curve ramps take longer than the trapezoidal ones.
    assert!(limited.cycle_time() > unlimited.cycle_time());
}

/// The timing grid's IK (targets built from products reused along constant tool orientation)
/// gives, to the last bit, the joint values of the one-pose entry point `solve_at` seeded the
/// same way, at placements with and without yaw; and the ISO cube really exercises the reuse.
#[test]
fn grid_ik_is_bit_identical_to_solving_each_node_alone() {
    let s = setup();
    let spec = PathSpec::bundled_iso_cube();
    let path = GeometricPath::new(&spec).unwrap();
    let planner = MotionPlanner::new(&path, &s.ik, &s.limits, &s.tool.tcp_in_flange, MotionOptions::default()).unwrap();
    let mut ws = MotionWorkspace::default();
    let mut planned = 0;
    for (at, yaw_deg) in [
        (AT, 0.0),
        (AT, 8.0),
        (AT, -10.0),
        ([-0.2, -0.8, 0.5], 0.0),
        ([-0.2, -0.8, 0.5], 15.0),
        ([-0.2, -0.8, 0.5], -20.0),
        ([0.3, -0.7, 0.4], 25.0),
    ] {
        let wobj = work_object_pose(at, f64::to_radians(yaw_deg));
        if planner.plan(&wobj, &mut ws).is_err() {
            continue; // infeasible placement: nothing to compare
        }
        planned += 1;
        let m = ws.grid_s.len();
        assert!(m > 500, "{m} nodes");
        let (mut q, mut rotations) = ([0.0; 6], Vec::<[u64; 9]>::new());
        for j in 1..m {
            let seed = &ws.grid_q[(j - 1) * 6..j * 6];
            planner.solve_at(&wobj, ws.grid_s[j], j, seed, true, &mut q).unwrap();
            let grid = &ws.grid_q[j * 6..(j + 1) * 6];
            assert!(
                q.iter().zip(grid).all(|(a, b)| a.to_bits() == b.to_bits()),
                "node {j} at {at:?}, yaw {yaw_deg}: {q:?} != {grid:?}"
            );
            let r = path.pose_at(ws.grid_s[j]).rotation;
            let bits: [u64; 9] = std::array::from_fn(|i| r.as_slice()[i].to_bits());
            if !rotations.contains(&bits) {
                rotations.push(bits);
            }
        }
        // Few distinct TCP rotations (bitwise) over many nodes: the reuse is exercised.
        assert!(
            rotations.len() < m / 10,
            "{} distinct rotations at {m} nodes",
            rotations.len()
        );
    }
    assert!(planned >= 4, "only {planned} placements planned");
}
