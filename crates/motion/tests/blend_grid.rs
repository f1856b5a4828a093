//! The timing grid in zone blends: on the default 4 mm step, a corner blended by z20 (a 32 mm
//! quadratic Bézier whose curvature rises from 25 to 71 1/m and back) had 8 grid intervals, and
//! between them both the planned profile (111 % of axis 3's acceleration limit along the exact IK
//! of the sampled path positions; the node-wise limits miss the peak of `q''(s)`) and the cubic
//! Hermite samples (tangents from central differences, an error of order `h q'''`) broke the
//! limits. Blends now get at least 16 intervals; these tests fail on the plain 4 mm grid.

use ps_kinematics::ArmIk;
use ps_model::{load_urdf, Drives, Pose, UrdfOptions};
use ps_motion::*;
use std::path::{Path, PathBuf};

/// p1 -> p2 (blended by ZONE) -> p3 of the MoveAbsJ module of `tests/rapid.rs`, fine at both ends,
/// tool0 pointing down.
const CORNER: &str = r#"
name = "p1 -> p2 (ZONE) -> p3"
speed = "v800"
zone = "fine"
[[target]]
xyz_m = [0.0, 0.0, 0.0]
rpy_deg = [0.0, 180.0, 0.0]
[[target]]
xyz_m = [0.3, 0.0, 0.0]
rpy_deg = [0.0, 180.0, 0.0]
zone = "ZONE"
[[target]]
xyz_m = [0.3, 0.2, 0.1]
rpy_deg = [0.0, 180.0, 0.0]
"#;

/// Work-object origins (m) of `tests/rapid.rs`, where the plain 4 mm grid broke axis 3's (first)
/// and axis 2's (second) acceleration limit in the z20 blend.
const PLACEMENTS: [[f64; 3]; 2] = [[0.6, -0.1, 0.3], [0.5, 0.1, 0.5]];

/// The controller period of the samples (s).
const DT: f64 = 0.004;

/// Most the sampled joint values may differ from the exact IK at the same path position (rad):
/// 15 µm at 1 m from the axis, below the 20 µm pose repeatability of the IRB 1600 (ISO 9283 RP,
/// data sheet). The plain 4 mm grid was 18 µrad off in the z20 blend and 290 µrad in the z5 one.
const INTERPOLATION_TOLERANCE_RAD: f64 = 1.5e-5;

struct Measured {
    /// Largest |q̈| over its limit of the samples (central differences of the sampled q).
    sampled: f64,
    /// The same of the exact IK at the samples' path positions (the planned profile itself).
    planned: f64,
    /// Largest |q - q_ik| at the samples (rad).
    interpolation_rad: f64,
}

fn measure(zone: &str, at: [f64; 3]) -> Measured {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let robot = load_urdf(&root.join("robots/irb1600/irb1600_10_12.urdf"), &UrdfOptions::default()).unwrap();
    let drives = Drives::load(&root.join("robots/irb1600/irb1600_10_12.drives.toml"), &robot).unwrap();
    let limits = JointLimits::new(&robot, Some(&drives));
    let ik = ArmIk::for_robot(&robot);
    let spec = PathSpec::from_toml(Path::new("corner.toml"), &CORNER.replace("ZONE", zone)).unwrap();
    let path = GeometricPath::new(&spec).unwrap();
    let options = MotionOptions::default();
    assert_eq!(options.path_step_m, DEFAULT_PATH_STEP_M);
    assert_eq!(options.dt, DT);
    let planner = MotionPlanner::new(&path, &ik, &limits, &Pose::default(), options).unwrap();
    let wobj = work_object_pose(at, 0.0);
    let mut ws = MotionWorkspace::default();
    planner.plan(&wobj, &mut ws).unwrap();
    let (n, dof) = (ws.samples(), ws.dof());
    let mut exact = vec![0.0; n * dof];
    let mut seed = ws.sample(0).0.to_vec();
    for k in 0..n {
        let q = &mut exact[k * dof..(k + 1) * dof];
        planner.solve_at(&wobj, ws.s[k], k, &seed, k > 0, q).unwrap();
        seed.copy_from_slice(q);
    }
    let mut m = Measured {
        sampled: 0.0,
        planned: 0.0,
        interpolation_rad: 0.0,
    };
    for k in 0..n {
        let (q, _, qdd) = ws.sample(k);
        for i in 0..dof {
            let limit = limits.acceleration[i];
            m.sampled = m.sampled.max(qdd[i].abs() / limit);
            m.interpolation_rad = m.interpolation_rad.max((q[i] - exact[k * dof + i]).abs());
            if k > 0 && k + 1 < n && ws.t[k + 1] - ws.t[k] == DT && ws.t[k] - ws.t[k - 1] == DT {
                let second = exact[(k + 1) * dof + i] - 2.0 * exact[k * dof + i] + exact[(k - 1) * dof + i];
                m.planned = m.planned.max((second / (DT * DT)).abs() / limit);
            }
        }
    }
    m
}

#[test]
fn z20_blend_on_the_default_grid_keeps_every_acceleration_limit() {
    for at in PLACEMENTS {
        let m = measure("z20", at);
        // The same as on a 2 mm grid (98.4 %, 97.7 %): the timing plans against 98 %.
        assert!(m.sampled <= 1.0, "at {at:?}: sampled {:.4} of a limit", m.sampled);
        assert!(m.planned <= 1.0, "at {at:?}: planned {:.4} of a limit", m.planned);
        assert!(
            m.interpolation_rad < INTERPOLATION_TOLERANCE_RAD,
            "at {at:?}: samples {:.3e} rad from the IK",
            m.interpolation_rad
        );
    }
}

#[test]
fn small_and_large_blends_keep_the_limits_and_the_path() {
    // z5: a blend shorter than two 4 mm steps; z50: one long enough for 4 mm (80 mm, 20 steps).
    for zone in ["z5", "z50"] {
        for at in PLACEMENTS {
            let m = measure(zone, at);
            assert!(m.sampled <= 1.0, "{zone} at {at:?}: sampled {:.4}", m.sampled);
            assert!(m.planned <= 1.0, "{zone} at {at:?}: planned {:.4}", m.planned);
            assert!(
                m.interpolation_rad < INTERPOLATION_TOLERANCE_RAD,
                "{zone} at {at:?}: samples {:.3e} rad from the IK",
                m.interpolation_rad
            );
        }
    }
}

#[test]
fn another_path_step_keeps_the_configuration_jump_rate() {
    let coarse = MotionOptions::default();
    assert_eq!(
        coarse.max_joint_step_rad,
        DEFAULT_JOINT_STEP_PER_M_RAD * DEFAULT_PATH_STEP_M
    );
    let fine = coarse.clone().with_path_step(0.001);
    assert_eq!(fine.path_step_m, 0.001);
    assert!((fine.max_joint_step_rad - DEFAULT_JOINT_STEP_PER_M_RAD * 0.001).abs() < 1e-15);
    // A custom threshold keeps its own rate; a broken one falls back to the default rate.
    let custom = MotionOptions {
        max_joint_step_rad: 0.1,
        ..coarse.clone()
    }
    .with_path_step(0.002);
    assert!((custom.max_joint_step_rad - 0.05).abs() < 1e-15);
    let broken = MotionOptions {
        path_step_m: 0.0,
        ..coarse
    }
    .with_path_step(0.002);
    assert!((broken.max_joint_step_rad - DEFAULT_JOINT_STEP_PER_M_RAD * 0.002).abs() < 1e-15);
    assert!(broken.validate().is_ok());
}
