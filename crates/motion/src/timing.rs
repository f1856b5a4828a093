//! Motion timing: the path-speed profile at the programmed speed under joint speed, joint
//! acceleration and (optionally) motor torque limits, with a controller cap on the TCP
//! acceleration and a path jerk limit, and its sampling at the controller period.
//!
//! Method (the standard forward-backward pass of time-optimal path parametrisation, on `x = ṡ²`):
//! 1. Grid the path (uniform steps between stops, denser near stops) and solve IK at every node
//!    in one arm configuration, each node nearest the previous one; derive `q'(s)`, `q''(s)` by
//!    central differences within each stop-to-stop stretch.
//! 2. Limit curve: `ṡ <= v_programmed`, `ṡ <= qd_max_i / |q'_i|` (slow-down policy), and the largest
//!    `ṡ` at which some `s̈` meets every acceleration limit `|q'_i s̈ + q''_i ṡ²| <= qdd_max_i`,
//!    the motor torque limits ([`TorqueLimits`]) and the cap `|s̈| <= a_tcp`: the TCP
//!    acceleration follows what the joints and motors allow at each pose, as in a controller's
//!    dynamic model ([`CONTROLLER_TCP_ACCELERATION_CAP_M_S2`] is set above that).
//! 3. Forward pass from each stop with the largest feasible `s̈`, backward pass from the next stop
//!    with the largest feasible deceleration (negative where the velocity terms allow only that);
//!    the profile is the minimum. Then jerk limiting ([`crate::jerk`]) in rounds with these
//!    passes: the path jerk `d³s/dt³` stays within [`MotionOptions::tcp_jerk_m_s3`] at every
//!    change of acceleration, while every pass only lowers `ṡ`.
//! 4. Time follows from constant `s̈` per grid step; samples at `k·dt` (plus the exact end) get
//!    `s, ṡ`, joint values by cubic Hermite interpolation between the IK-solved grid nodes, and
//!    joint velocities and accelerations by central differences in time.
//!
//! What the jerk limit does not bound: the jerk of the TCP vector and of the joints,
//! `q' s⃛ + 3 q'' ṡ s̈ + q‴ ṡ³`, where the path's curvature jumps (the ends of a zone blend):
//! there `q''` jumps, and the joint jerk is bounded only by the sampling.

use crate::geometry::GeometricPath;
use crate::MotionError;
use nalgebra::{Matrix3, Vector3};
use ps_dynamics::central_differences;
use ps_kinematics::{ArmIk, Config, IkFailure, OpwLanes, OpwSolver, LANES_GIVE_SCALAR_BITS, OPW_LANES};
use ps_model::Pose;

/// What to do when the programmed speed would drive a joint past its speed limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpeedPolicy {
    /// The controller slows the TCP locally; the cycle time grows.
    SlowDown,
    /// The placement is infeasible (the published filter's rule).
    Reject,
}

impl std::str::FromStr for SpeedPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "slow-down" => Ok(SpeedPolicy::SlowDown),
            "reject" => Ok(SpeedPolicy::Reject),
            _ => Err(format!("unknown policy '{s}': use slow-down or reject")),
        }
    }
}

/// The motor torque the drives give, seen at the joint side of each motor (before the gear), for
/// torque-limited timing. With `τ(s) = A(s) s̈ + B(s) ṡ² + G(s)` the rigid-body joint torque along
/// the path (from the robot's inverse dynamics) and `C` the drives file's joint-to-motor coupling
/// (identity without one), axis `i` carries `τ_m,i = (C^-T τ)_i + J_i r_i² (C q̈)_i`, and timing
/// keeps `|τ_m,i| <= margin · peak_i r_i η_i - F_i(|v_i|)` with `v = C q̇` the motor's speed in
/// joint units and `F_i(v) = r_i (Fc_i + (Fs_i - Fc_i) exp(-(r_i v/ωst_i)²)) + Fv_i r_i² v` the
/// friction at that speed (Stribeck where the drives file gives it; rotor inertia and friction
/// taken to the joint side, the efficiency of driving applied to all of it, and the friction's
/// smoothed sign taken as 1: each errs on the safe side).
#[derive(Clone, Debug)]
pub struct TorqueLimits {
    pub model: ps_dynamics::DynamicsModel,
    /// Peak motor torque x gear ratio x gear efficiency (N·m, joint side).
    pub limit_nm: Vec<f64>,
    /// Rotor inertia reflected to the joint, J r² (kg·m²).
    pub rotor_kg_m2: Vec<f64>,
    /// Coulomb friction at the joint, Fc r (N·m).
    pub coulomb_nm: Vec<f64>,
    /// Viscous friction at the joint, Fv r² (N·m per rad/s).
    pub viscous_nm_s_per_rad: Vec<f64>,
    /// Stribeck friction per axis, joint side: (static minus Coulomb level (Fs - Fc) r in N·m,
    /// 1 / the Stribeck speed in joint units, r / ωst in s/rad); `None` for Coulomb + viscous.
    pub stribeck: Vec<Option<(f64, f64)>>,
    /// The coupling `C` and `C^-T` (row-major, n x n); `None` for the identity.
    pub coupling: Option<(Vec<f64>, Vec<f64>)>,
}

impl TorqueLimits {
    /// The limits of `drives` for the inverse-dynamics model `model` (robot and tool).
    pub fn new(model: ps_dynamics::DynamicsModel, drives: &ps_model::Drives) -> TorqueLimits {
        let a = &drives.axis;
        let flat = |m: Vec<Vec<f64>>| m.into_iter().flatten().collect::<Vec<f64>>();
        TorqueLimits {
            model,
            limit_nm: a
                .iter()
                .map(|d| d.peak_torque_nm * d.gear_ratio * d.gear_efficiency)
                .collect(),
            rotor_kg_m2: a
                .iter()
                .map(|d| d.rotor_inertia_kg_m2 * d.gear_ratio * d.gear_ratio)
                .collect(),
            coulomb_nm: a.iter().map(|d| d.coulomb_friction_nm * d.gear_ratio).collect(),
            viscous_nm_s_per_rad: a
                .iter()
                .map(|d| d.viscous_friction_nm_s_per_rad * d.gear_ratio * d.gear_ratio)
                .collect(),
            stribeck: a
                .iter()
                .map(|d| match (d.static_friction_nm, d.stribeck_speed_rad_s) {
                    (Some(fs), Some(w)) => Some(((fs - d.coulomb_friction_nm) * d.gear_ratio, d.gear_ratio / w)),
                    _ => None,
                })
                .collect(),
            coupling: drives
                .coupling
                .clone()
                .zip(drives.coupling_inverse_transpose())
                .map(|(c, inv_t)| (flat(c), flat(inv_t))),
        }
    }

    /// The friction (N·m, joint side) timing reserves on axis `i` at the motor speed
    /// `axis_speed` (rad/s in joint units, `|C q̇|_i`): Coulomb, plus the Stribeck excess that
    /// decays with speed, plus viscous.
    #[inline]
    pub fn friction_bound_nm(&self, i: usize, axis_speed: f64) -> f64 {
        let v = axis_speed.abs();
        let stribeck = match self.stribeck[i] {
            Some((excess, inv_speed)) => {
                let x = v * inv_speed;
                excess * (-x * x).exp()
            }
            None => 0.0,
        };
        self.coulomb_nm[i] + stribeck + self.viscous_nm_s_per_rad[i] * v
    }

    /// The torque terms of the axes (motor side in joint units) from the joints': `τ_m = C^-T τ`
    /// and the rotor term, `a_m = C^-T a + J r² (C q')`, `b_m = C^-T b + J r² (C q'')`,
    /// `g_m = C^-T g`, and the axes' path derivatives `dq_m = C q'`, in place (`scratch` holds
    /// n values). With the motor torque `a_m s̈ + b_m ṡ² + g_m` on each axis.
    #[allow(clippy::too_many_arguments)]
    pub fn to_axes(
        &self,
        a: &mut [f64],
        b: &mut [f64],
        g: &mut [f64],
        dq: &mut [f64],
        ddq: &mut [f64],
        scratch: &mut [f64],
    ) {
        if let Some((c, inv_t)) = &self.coupling {
            let n = a.len();
            let apply = |m: &[f64], v: &mut [f64], scratch: &mut [f64]| {
                for (i, s) in scratch.iter_mut().enumerate().take(n) {
                    *s = (0..n).map(|j| m[i * n + j] * v[j]).sum();
                }
                v.copy_from_slice(&scratch[..n]);
            };
            apply(inv_t, a, scratch);
            apply(inv_t, b, scratch);
            apply(inv_t, g, scratch);
            apply(c, dq, scratch);
            apply(c, ddq, scratch);
        }
        for i in 0..a.len() {
            a[i] += self.rotor_kg_m2[i] * dq[i];
            b[i] += self.rotor_kg_m2[i] * ddq[i];
        }
    }
}

/// Joint limits that timing respects (rad/s, rad/s²).
#[derive(Clone, Debug)]
pub struct JointLimits {
    pub speed: Vec<f64>,
    pub acceleration: Vec<f64>,
}

impl JointLimits {
    /// Speeds from the URDF; accelerations from the drives file, else `DEFAULT_ACCELERATION_TIME`
    /// (full speed reached in 0.25 s).
    pub fn new(robot: &ps_model::Robot, drives: Option<&ps_model::Drives>) -> JointLimits {
        let speed: Vec<f64> = robot.joints.iter().map(|j| j.speed_limit).collect();
        let acceleration = match drives {
            Some(d) => d.axis.iter().map(|a| a.acceleration_limit_rad_s2).collect(),
            None => speed.iter().map(|v| v / DEFAULT_ACCELERATION_TIME).collect(),
        };
        JointLimits { speed, acceleration }
    }
}

/// Narrows the path-acceleration interval `bounds` to the s̈ with `|a s̈ + b| <= limit`; false
/// when no s̈ satisfies it (a limit that is not positive, or `|b|` beyond it with `a` = 0).
#[inline]
fn narrow(bounds: &mut (f64, f64), a: f64, b: f64, limit: f64) -> bool {
    if limit <= 0.0 {
        return false;
    }
    if a.abs() < 1e-12 {
        return b.abs() <= limit;
    }
    let (l, u) = ((-limit - b) / a, (limit - b) / a);
    let (l, u) = if a > 0.0 { (l, u) } else { (u, l) };
    bounds.0 = bounds.0.max(l);
    bounds.1 = bounds.1.min(u);
    true
}

/// `bounds` narrowed by every joint's acceleration limit, `|q'_i s̈ + q''_i x| <= margin ·
/// acceleration_i` ([`narrow`] per axis, in axis order); `None` when no s̈ satisfies them all.
/// The same bits as the loop of [`narrow`]s, written without its early exit and branches so the
/// axes' divisions overlap (this runs a few times per timing node).
#[inline]
fn joint_accel_bounds(
    bounds: (f64, f64),
    dq: &[f64],
    ddq: &[f64],
    x: f64,
    acceleration: &[f64],
    margin: f64,
) -> Option<(f64, f64)> {
    // Six axes (the arms this is for) as arrays of known length, which LLVM unrolls.
    if let (Ok(dq), Ok(ddq), Ok(acceleration)) = (
        <&[f64; 6]>::try_from(dq),
        <&[f64; 6]>::try_from(ddq),
        <&[f64; 6]>::try_from(acceleration),
    ) {
        return axes_accel_bounds(bounds, dq, ddq, x, acceleration, margin);
    }
    axes_accel_bounds(bounds, dq, ddq, x, acceleration, margin)
}

/// [`joint_accel_bounds`] over slices or arrays of axes.
#[inline(always)]
fn axes_accel_bounds<S: AsRef<[f64]> + ?Sized>(
    bounds: (f64, f64),
    dq: &S,
    ddq: &S,
    x: f64,
    acceleration: &S,
    margin: f64,
) -> Option<(f64, f64)> {
    let (dq, ddq, acceleration) = (dq.as_ref(), ddq.as_ref(), acceleration.as_ref());
    let (mut lo, mut hi) = bounds;
    let mut empty = false;
    for ((&a, &dd), &acc) in dq.iter().zip(ddq).zip(acceleration) {
        let (b, limit) = (dd * x, acc * margin);
        let (p, q) = ((-limit - b) / a, (limit - b) / a);
        let (l, u) = if a > 0.0 { (p, q) } else { (q, p) };
        let tiny = a.abs() < 1e-12;
        empty |= limit <= 0.0 || (tiny && b.abs() > limit);
        lo = if tiny { lo } else { lo.max(l) };
        hi = if tiny { hi } else { hi.min(u) };
    }
    (!empty).then_some((lo, hi))
}

/// The joint acceleration limits of every timing node, prepared once per profile so that
/// [`MotionPlanner::accel_bounds`] costs a few multiply-adds instead of two divisions per axis.
/// Axis `i` of node `j` bounds `s̈` to `[-w - r x, w - r x]` at `x = ṡ²`, with `w = margin ·
/// acceleration_i / |q'_i|` and `r = q''_i / q'_i` (the same interval as [`narrow`]'s `((∓limit -
/// q''_i x) / q'_i)`, rounded differently: within a few ulps of the terms `w` and `r x`, see
/// the test `accel_coefficients_bound_the_narrow_loop`). A node with an axis whose `|q'|` is
/// below [`narrow`]'s threshold, a limit that is not positive or a `w` or `r` that is not finite
/// is marked `exact`: its bounds come from [`joint_accel_bounds`] as before.
#[derive(Clone, Debug, Default)]
struct JointAccelCoefficients {
    /// `w` per node and axis (node-major).
    half_width: Vec<f64>,
    /// `r` per node and axis (node-major).
    slope: Vec<f64>,
    /// Per node: use [`joint_accel_bounds`] (see above).
    exact: Vec<bool>,
}

impl JointAccelCoefficients {
    /// The coefficients of `m` nodes of `dof` axes from the path derivatives `dq`, `ddq`
    /// (node-major) and the limits `acceleration · margin`.
    fn prepare(&mut self, dof: usize, dq: &[f64], ddq: &[f64], acceleration: &[f64], margin: f64) {
        let m = dq.len() / dof.max(1);
        self.half_width.resize(m * dof, 0.0);
        self.slope.resize(m * dof, 0.0);
        self.exact.clear();
        self.exact.resize(m, false);
        if dof == 0 {
            return;
        }
        let (w, r, exact) = (&mut self.half_width[..], &mut self.slope[..], &mut self.exact[..]);
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, just checked.
            unsafe { prepare_nodes_avx(dof, dq, ddq, acceleration, margin, w, r, exact) };
            return;
        }
        prepare_nodes(dof, dq, ddq, acceleration, margin, w, r, exact);
    }

    /// `bounds` narrowed by node `j`'s axes at `x = ṡ²` (a node not marked `exact`).
    #[inline(always)]
    fn bounds(&self, dof: usize, j: usize, bounds: (f64, f64), x: f64) -> (f64, f64) {
        let range = j * dof..(j + 1) * dof;
        let (w, r) = (&self.half_width[range.clone()], &self.slope[range]);
        if let (Ok(w), Ok(r)) = (<&[f64; 6]>::try_from(w), <&[f64; 6]>::try_from(r)) {
            return interval_of_six_axes(bounds, w, r, x);
        }
        let (mut lo, mut hi) = bounds;
        for (&w, &r) in w.iter().zip(r) {
            let c = r * x;
            (lo, hi) = (larger(-w - c, lo), smaller(w - c, hi));
        }
        (lo, hi)
    }
}

/// [`JointAccelCoefficients::prepare`]'s loop over the nodes (`w`, `r` node-major, `exact` per
/// node), inlined into [`prepare_nodes_avx`] and the portable caller.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn prepare_nodes(
    dof: usize,
    dq: &[f64],
    ddq: &[f64],
    acceleration: &[f64],
    margin: f64,
    w: &mut [f64],
    r: &mut [f64],
    exact: &mut [bool],
) {
    let nodes = dq
        .chunks_exact(dof)
        .zip(ddq.chunks_exact(dof))
        .zip(w.chunks_exact_mut(dof).zip(r.chunks_exact_mut(dof)))
        .zip(exact.iter_mut());
    for (((dq, ddq), (w, r)), exact) in nodes {
        // Six axes as arrays of known length (two lanes per instruction, four with AVX), else
        // slices.
        *exact = match (
            <&[f64; 6]>::try_from(dq),
            <&[f64; 6]>::try_from(ddq),
            <&[f64; 6]>::try_from(acceleration),
            <&mut [f64; 6]>::try_from(&mut *w),
            <&mut [f64; 6]>::try_from(&mut *r),
        ) {
            (Ok(dq), Ok(ddq), Ok(acceleration), Ok(w), Ok(r)) => node_coefficients(dq, ddq, acceleration, margin, w, r),
            _ => node_coefficients(dq, ddq, acceleration, margin, w, r),
        };
    }
}

/// [`prepare_nodes`] compiled for AVX: its two divisions per node and axis (the limit curve's
/// largest cost after the IK) four lanes per instruction instead of two. AVX's packed division
/// rounds as SSE2's does (IEEE 754, correctly rounded), and without the `fma` feature nothing is
/// fused, so the values are the portable loop's bits (tested).
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx")]
unsafe fn prepare_nodes_avx(
    dof: usize,
    dq: &[f64],
    ddq: &[f64],
    acceleration: &[f64],
    margin: f64,
    w: &mut [f64],
    r: &mut [f64],
    exact: &mut [bool],
) {
    prepare_nodes(dof, dq, ddq, acceleration, margin, w, r, exact)
}

/// One node's `w` and `r` (see [`JointAccelCoefficients`]); true when the node needs the exact
/// code: `narrow`'s cases that are not an interval (a limit that is not positive, `|q'|` below its
/// threshold) and values that are not finite (which `f64::max` would skip). Without
/// short-circuits, so that the axes run side by side.
#[inline(always)]
fn node_coefficients<S: AsRef<[f64]> + AsMut<[f64]> + ?Sized, C: AsRef<[f64]> + ?Sized>(
    dq: &C,
    ddq: &C,
    acceleration: &C,
    margin: f64,
    w: &mut S,
    r: &mut S,
) -> bool {
    let (dq, ddq, acceleration) = (dq.as_ref(), ddq.as_ref(), acceleration.as_ref());
    let (w, r) = (w.as_mut(), r.as_mut());
    let mut exact = false;
    for i in 0..w.len() {
        let (a, limit) = (dq[i], acceleration[i] * margin);
        w[i] = limit / a.abs();
        r[i] = ddq[i] / a;
        exact |= (limit <= 0.0) | (a.abs() < 1e-12) | !(w[i].is_finite() & r[i].is_finite());
    }
    exact
}

/// `a` if above `b`, else `b` (one `maxsd`; the operands here are never NaN).
#[inline(always)]
fn larger(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// `a` if below `b`, else `b` (one `minsd`).
#[inline(always)]
fn smaller(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// The intersection of `bounds` with the six axes' `[-w - r x, w - r x]`: the ends of all six
/// first (two lanes per instruction), then their largest and smallest in a tree (the same
/// values as in axis order: a maximum is exact; finite operands, see
/// [`JointAccelCoefficients::prepare`]).
#[inline(always)]
fn interval_of_six_axes(bounds: (f64, f64), w: &[f64; 6], r: &[f64; 6], x: f64) -> (f64, f64) {
    let c: [f64; 6] = std::array::from_fn(|i| r[i] * x);
    let l: [f64; 6] = std::array::from_fn(|i| -w[i] - c[i]);
    let u: [f64; 6] = std::array::from_fn(|i| w[i] - c[i]);
    let lo = larger(
        larger(larger(l[0], l[1]), larger(l[2], l[3])),
        larger(larger(l[4], l[5]), bounds.0),
    );
    let hi = smaller(
        smaller(smaller(u[0], u[1]), smaller(u[2], u[3])),
        smaller(smaller(u[4], u[5]), bounds.1),
    );
    (lo, hi)
}

/// The limit curve's `ṡ²` from the speeds alone at a node: the programmed speed `v` and every
/// axis's `margin · speed_i / |q'_i|` (axes with `|q'_i|` above 1e-12), squared. The same bits as
/// [`speed_limit_sq_every_axis`], the loop it replaces (tested): squaring is monotone, so the
/// square of the smallest speed is the smallest square, and an axis's division is skipped where
/// its quotient cannot be below the smallest speed so far (its `|q'_i|` times that speed is
/// below `margin · speed_i` by more than the products' rounding).
#[inline(always)]
fn speed_limit_sq(v: f64, dq: &[f64], speed: &[f64], margin: f64) -> f64 {
    let mut slowest = v.abs();
    for (&dq, &speed) in dq.iter().zip(speed) {
        let (d, allowed) = (dq.abs(), speed * margin);
        // NaN and infinite `slowest` fail the test and take the division, as before.
        let cannot_bind = d * slowest * QUOTIENT_GUARD < allowed;
        if d > 1e-12 && !cannot_bind {
            slowest = slowest.min(allowed / d);
        }
    }
    slowest * slowest
}

/// 1 + 2^-40: a product `d · v` this far below `allowed` means `allowed / d > v` after rounding
/// (each of the product and the quotient is within half an ulp, 2^-53, of its exact value).
const QUOTIENT_GUARD: f64 = 1.0 + 1.0 / (1u64 << 40) as f64;

/// The loop [`speed_limit_sq`] replaces: a division per moving axis.
#[cfg_attr(not(test), allow(dead_code))]
fn speed_limit_sq_every_axis(v: f64, dq: &[f64], speed: &[f64], margin: f64) -> f64 {
    let mut x = v * v;
    for (&dq, &speed) in dq.iter().zip(speed) {
        let d = dq.abs();
        if d > 1e-12 {
            let vj = speed * margin / d;
            x = x.min(vj * vj);
        }
    }
    x
}

/// True when some axis moves more than `max_step_rad` from `seed` to `q`: `|q_i - seed_i| >
/// max_step_rad` for some `i`, the test of [`MotionPlanner::build_grid`]'s loop over the axes,
/// evaluated on every axis without an early exit (six axes as arrays, which LLVM vectorises).
#[inline(always)]
fn any_step_above(q: &[f64], seed: &[f64], max_step_rad: f64) -> bool {
    let above = |q: &[f64], seed: &[f64]| {
        q.iter()
            .zip(seed)
            .fold(false, |any, (&q, &seed)| any | ((q - seed).abs() > max_step_rad))
    };
    if let (Ok(q), Ok(seed)) = (<&[f64; 6]>::try_from(q), <&[f64; 6]>::try_from(seed)) {
        return above(q, seed);
    }
    above(q, seed)
}

/// Hermite interpolation of one sample's joint values between timing nodes `j` and `j + 1`:
/// `row_i = h00 q0_i + h10 hs q0'_i + h01 q1_i + h11 hs q1'_i` with `q` and `dq` the two nodes'
/// rows (`2 dof` values, node `j` first) and `basis` = (h00, h10, h01, h11). Six axes as arrays
/// (no bounds check per axis), else slices; the same operations either way.
#[inline(always)]
fn hermite_row(row: &mut [f64], q: &[f64], dq: &[f64], basis: [f64; 4], hs: f64) {
    if let (Ok(row), Ok(q), Ok(dq)) = (
        <&mut [f64; 6]>::try_from(&mut *row),
        <&[f64; 12]>::try_from(q),
        <&[f64; 12]>::try_from(dq),
    ) {
        return hermite_row_axes(row, q, dq, basis, hs);
    }
    hermite_row_axes(row, q, dq, basis, hs)
}

/// [`hermite_row`] over slices or arrays of axes.
#[inline(always)]
fn hermite_row_axes<R: AsMut<[f64]> + ?Sized, Q: AsRef<[f64]> + ?Sized>(
    row: &mut R,
    q: &Q,
    dq: &Q,
    basis: [f64; 4],
    hs: f64,
) {
    let [h00, h10, h01, h11] = basis;
    let row = row.as_mut();
    let (q0, q1) = q.as_ref().split_at(row.len());
    let (dq0, dq1) = dq.as_ref().split_at(row.len());
    for ((((v, &q0), &q1), &dq0), &dq1) in row.iter_mut().zip(q0).zip(q1).zip(dq0).zip(dq1) {
        *v = h00 * q0 + h10 * hs * dq0 + h01 * q1 + h11 * hs * dq1;
    }
}

/// Time step (s) of the S-curve's jerk phase between the extra timing nodes near stops.
const RAMP_NODE_TIME: f64 = 0.004;

/// Most rounds of [`MotionPlanner::limit_jerk`]; the ISO cube converges in two or three.
const JERK_ROUNDS: usize = 6;

/// A jerk-limiting round whose acceleration passes lower no `ṡ²` by more than this fraction of
/// the profile's top `ṡ²` ends the rounds.
const JERK_CONVERGED: f64 = 1e-4;

/// The jerk passes plan against this fraction of the jerk limit: the acceleration passes after
/// the last round may steepen a node slightly, and the controller samples see the profile's
/// piecewise-constant acceleration through numerical differences.
const JERK_PLANNING_FRACTION: f64 = 0.95;

/// Default of [`MotionOptions::tcp_acceleration_m_s2`]: a controller's cap on the TCP
/// acceleration (m/s²) set above what the joints give, so that the joint acceleration and motor
/// torque limits bind at each pose as in a controller's dynamic model (ABB's `AccSet 100, 100`
/// leaves the acceleration to the dynamic model). Derivation: axis 1 alone at the bundled
/// drives' 10 rad/s² moves the TCP at the 1.2 m reach of the IRB 1600-10/1.2 by 12 m/s², axes 2
/// and 3 together by about 20 m/s²; 30 m/s² is above both and still bounds paths along which no
/// joint moves (pure tool rotations about the TCP are not linear moves here).
pub const CONTROLLER_TCP_ACCELERATION_CAP_M_S2: f64 = 30.0;

/// Default of [`MotionOptions::tcp_jerk_m_s3`]: path jerk limit (m/s³) at every change of TCP
/// acceleration.
pub const DEFAULT_TCP_JERK_M_S3: f64 = 50.0;

/// Without drive data, a joint reaches its full speed in this time (s).
pub const DEFAULT_ACCELERATION_TIME: f64 = 0.25;

/// Default of [`MotionOptions::max_samples_per_cycle`]: 2 million samples (8,000 s at 4 ms, about
/// 0.5 GB of trajectory buffers for 6 axes) bound the memory and time of one timed path.
pub const DEFAULT_MAX_SAMPLES_PER_CYCLE: u64 = 2_000_000;

/// Most timing-grid nodes (each an IK solve) a planner builds: a path thousands of metres long
/// or with a jerk limit near zero is refused instead.
pub const MAX_TIMING_NODES: usize = 4_000_000;

/// Below this path speed (m/s) between two timing nodes the TCP is considered stopped there.
const MIN_PATH_SPEED_M_S: f64 = 1e-9;

/// Integration steps per stop-to-stop stretch of [`estimate_samples_per_cycle`].
const ESTIMATE_STEPS_PER_STRETCH: usize = 1000;

/// A lower bound on the controller samples of one cycle of `path` under `options`, before any
/// IK or joint limit: the time of the fastest motion the programmed speed and the TCP
/// acceleration and jerk ramps to and from every stop allow (joint limits only slow it further),
/// divided by the controller period.
pub fn estimate_samples_per_cycle(path: &GeometricPath, options: &MotionOptions) -> f64 {
    let (acc, jerk) = (options.tcp_acceleration_m_s2, options.tcp_jerk_m_s3);
    let bound = |s: f64, d: f64| {
        let v = path.speed_limit_at(s);
        let ramp = if jerk.is_finite() {
            crate::scurve::ramp_speed(d, v, acc, jerk)
        } else {
            (2.0 * acc * d.max(0.0)).sqrt()
        };
        v.min(ramp)
    };
    let mut time_s = 0.0;
    for w in path.stops.windows(2) {
        let (a, b) = (w[0], w[1]);
        let ds = (b - a) / ESTIMATE_STEPS_PER_STRETCH as f64;
        if ds.is_nan() || ds <= 0.0 {
            continue;
        }
        let mut v_prev = 0.0;
        for k in 1..=ESTIMATE_STEPS_PER_STRETCH {
            let s = a + ds * k as f64;
            let v = bound(s, (s - a).min(b - s));
            // The speed bound is monotone between ramps: the faster end bounds the step's time.
            let v_max = f64::max(v_prev, v);
            if v_max > 0.0 {
                time_s += ds / v_max;
            }
            v_prev = v;
        }
    }
    time_s / options.dt
}

/// Timing-grid intervals per zone blend at least: within a blend the path curvature, and with it
/// the joints' `q''(s)`, changes over the blend's own length `L`, so the error of the node-wise
/// limits and of the Hermite samples between nodes (of order `h q'''`, `q''' ~ q'' / L`) is a
/// fraction of about `h / L` of the curvature term. 16 intervals on the z20 corner of
/// `tests/blend_grid.rs` (a 32 mm blend) keep the sampled accelerations within the limits where
/// the 8 of a 4 mm step reached 111 %.
const BLEND_INTERVALS: f64 = 16.0;

/// Every zone blend of `path` as (first s, last s, largest node spacing) in path order: at most
/// `path_step_m`, and at most the blend's length over [`BLEND_INTERVALS`].
fn blend_spans(path: &GeometricPath, path_step_m: f64) -> Vec<(f64, f64, f64)> {
    path.pieces
        .iter()
        .zip(&path.start_s)
        .filter(|(p, _)| p.is_blend && p.length > 0.0)
        .map(|(p, &s0)| (s0, s0 + p.length, path_step_m.min(p.length / BLEND_INTERVALS)))
        .collect()
}

/// Appends the nodes `stretch_s` of one stretch to `grid_s` with the part of each interval that
/// lies in a blend of `blends` split into equal parts no longer than that blend's spacing (its
/// ends become nodes unless within half a spacing of one). `cursor` is the first blend not yet
/// passed (stretches come in path order); `too_many` makes the error of a grid above
/// [`MAX_TIMING_NODES`].
fn refine_blends(
    stretch_s: &[f64],
    blends: &[(f64, f64, f64)],
    cursor: &mut usize,
    grid_s: &mut Vec<f64>,
    too_many: impl Fn(usize) -> MotionError,
) -> Result<(), MotionError> {
    for (k, &s0) in stretch_s.iter().enumerate() {
        grid_s.push(s0);
        let Some(&s1) = stretch_s.get(k + 1) else {
            break;
        };
        while *cursor < blends.len() && blends[*cursor].1 <= s0 {
            *cursor += 1;
        }
        let mut last = s0;
        for &(b0, b1, spacing) in blends[*cursor..].iter().take_while(|b| b.0 < s1) {
            let (lo, hi) = (b0.max(s0), b1.min(s1));
            let parts = ((hi - lo) / spacing).ceil().max(1.0);
            if grid_s.len() as f64 + parts > MAX_TIMING_NODES as f64 {
                return Err(too_many(grid_s.len() + parts as usize));
            }
            let parts = parts as usize;
            for i in 0..=parts {
                let s = lo + (hi - lo) * i as f64 / parts as f64;
                if s - last > 0.5 * spacing && s1 - s > 0.5 * spacing {
                    grid_s.push(s);
                    last = s;
                }
            }
        }
    }
    if grid_s.len() > MAX_TIMING_NODES {
        return Err(too_many(grid_s.len()));
    }
    Ok(())
}

/// Default largest path step of the timing grid (m). 4 mm: on the bundled robot's 50 mm scan the
/// energies are within 0.15 % of a 1 mm grid's, the same top ten placements, for about a fifth
/// less CPU than 2 mm; zone blends get finer nodes ([`BLEND_INTERVALS`]) (README, "Motion timing").
pub const DEFAULT_PATH_STEP_M: f64 = 0.004;

/// Finest timing-grid step worth asking for (m): 0.1 mm, five times the 20 µm pose repeatability
/// of the IRB 1600 (ISO 9283 RP, data sheet), the floor of the scan grid too
/// (`crates/scan/src/grid.rs`). With [`DEFAULT_PATH_STEP_M`] as the coarsest verified step, the
/// range a front end (the CLI's `--path-step`) offers; the library itself takes any positive step.
pub const MIN_PATH_STEP_M: f64 = 1e-4;

/// Default configuration-jump threshold per metre of path (rad/m): a joint turning faster than this
/// along the path between two grid nodes has jumped to another IK branch (0.5 rad per 4 mm step,
/// a rate so that any grid step keeps the same placements; a branch change is a jump of the order
/// of π).
pub const DEFAULT_JOINT_STEP_PER_M_RAD: f64 = 125.0;

/// Settings of motion timing.
#[derive(Clone, Debug)]
pub struct MotionOptions {
    /// Controller sampling period (s).
    pub dt: f64,
    /// Largest path step of the timing grid (m).
    pub path_step_m: f64,
    /// Controller cap on the path (TCP) acceleration (m/s²), on top of the joint acceleration
    /// and motor torque limits at each pose ([`CONTROLLER_TCP_ACCELERATION_CAP_M_S2`]).
    pub tcp_acceleration_m_s2: f64,
    /// Path jerk limit `|d³s/dt³|` (m/s³) at every change of acceleration; infinite for none
    /// (acceleration-limited profile).
    pub tcp_jerk_m_s3: f64,
    pub policy: SpeedPolicy,
    /// When the path would need more motor torque than a drive's peak: `SlowDown` (the timing
    /// limits the path acceleration to what the motors give, as a controller's dynamic model
    /// does; needs [`MotionPlanner::with_torque_limits`]) or `Reject` (checked after timing).
    pub torque_policy: SpeedPolicy,
    pub config: Config,
    /// Timing plans against this fraction of the joint limits, so that the sampled trajectory
    /// (differentiated numerically) stays within the full limits.
    pub limit_margin: f64,
    /// A joint step larger than this between neighbouring grid nodes is a configuration jump (rad).
    pub max_joint_step_rad: f64,
    /// The most controller samples one cycle may take: [`MotionPlanner::new`] refuses a path whose
    /// [`estimate_samples_per_cycle`] is above it, [`MotionPlanner::plan`] a placement whose joint
    /// limits slow it past it ([`PathFailure::TooSlow`]).
    pub max_samples_per_cycle: u64,
}

impl MotionOptions {
    /// Checks every field's range; the error names the field and the range.
    pub fn validate(&self) -> Result<(), MotionError> {
        let bad = |field: &str, value: f64, range: &str| {
            Err(MotionError::Settings(format!(
                "MotionOptions::{field} = {value}: give {range}"
            )))
        };
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt", self.dt, "the controller period in seconds, e.g. 0.004");
        }
        if !(self.path_step_m.is_finite() && self.path_step_m > 0.0) {
            return bad("path_step_m", self.path_step_m, "a positive step in metres, e.g. 0.004");
        }
        if !(self.tcp_acceleration_m_s2.is_finite() && self.tcp_acceleration_m_s2 > 0.0) {
            return bad(
                "tcp_acceleration_m_s2",
                self.tcp_acceleration_m_s2,
                "a positive finite m/s², e.g. 30 (a controller cap above what the joints give)",
            );
        }
        if self.tcp_jerk_m_s3.is_nan() || self.tcp_jerk_m_s3 <= 0.0 {
            return bad(
                "tcp_jerk_m_s3",
                self.tcp_jerk_m_s3,
                "a positive m/s³ (infinite for none), e.g. 50",
            );
        }
        if !(self.limit_margin > 0.0 && self.limit_margin <= 1.0) {
            return bad("limit_margin", self.limit_margin, "a fraction in (0, 1], e.g. 0.98");
        }
        if !(self.max_joint_step_rad.is_finite() && self.max_joint_step_rad > 0.0) {
            return bad(
                "max_joint_step_rad",
                self.max_joint_step_rad,
                "a positive angle in rad, e.g. 0.25",
            );
        }
        if self.max_samples_per_cycle < 3 {
            return bad("max_samples_per_cycle", self.max_samples_per_cycle as f64, "at least 3");
        }
        Ok(())
    }

    /// These options on a timing grid of step `path_step_m` (m), with the configuration-jump
    /// threshold scaled to keep its rate per metre of path ([`DEFAULT_JOINT_STEP_PER_M_RAD`] by
    /// default), so that a finer or coarser grid sees the same jumps. Checked by [`Self::validate`].
    pub fn with_path_step(mut self, path_step_m: f64) -> Self {
        let rate_rad_per_m = self.max_joint_step_rad / self.path_step_m;
        // Options whose step or threshold is out of range keep the default rate.
        let rate_rad_per_m = if rate_rad_per_m.is_finite() && rate_rad_per_m > 0.0 {
            rate_rad_per_m
        } else {
            DEFAULT_JOINT_STEP_PER_M_RAD
        };
        self.path_step_m = path_step_m;
        self.max_joint_step_rad = rate_rad_per_m * path_step_m;
        self
    }
}

impl Default for MotionOptions {
    fn default() -> Self {
        MotionOptions {
            dt: 0.004,
            path_step_m: DEFAULT_PATH_STEP_M,
            tcp_acceleration_m_s2: CONTROLLER_TCP_ACCELERATION_CAP_M_S2,
            tcp_jerk_m_s3: DEFAULT_TCP_JERK_M_S3,
            policy: SpeedPolicy::SlowDown,
            torque_policy: SpeedPolicy::SlowDown,
            config: Config::DEFAULT,
            limit_margin: 0.98,
            max_joint_step_rad: DEFAULT_JOINT_STEP_PER_M_RAD * DEFAULT_PATH_STEP_M,
            max_samples_per_cycle: DEFAULT_MAX_SAMPLES_PER_CYCLE,
        }
    }
}

/// Why a placement's path cannot be executed. `point` is a grid node or a sample index as said.
#[derive(Clone, Debug, PartialEq)]
pub enum PathFailure {
    /// No IK solution in the configuration at a path point (TCP position in the base frame).
    Unreachable { point: usize, s: f64, position: [f64; 3] },
    /// Axis `axis` (0-based) would leave its range.
    JointLimit {
        point: usize,
        s: f64,
        axis: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// Axis `axis` would exceed its speed limit at the programmed speed (reject policy).
    JointSpeed {
        point: usize,
        s: f64,
        axis: usize,
        value: f64,
        limit: f64,
    },
    /// Between two neighbouring path points an axis moves more than the threshold (a flip
    /// through a singularity).
    ConfigurationJump {
        point: usize,
        s: f64,
        axis: usize,
        step: f64,
    },
    /// The path crosses a singularity: the TCP would have to stop there.
    Singularity { point: usize, s: f64, kind: String },
    /// The path speed collapses (the TCP would stop mid-path), or the cycle needs more samples
    /// than [`MotionOptions::max_samples_per_cycle`]; `cause` names the binding limit.
    TooSlow { point: usize, s: f64, cause: String },
    /// The caller's arguments do not fit (slices of the wrong length).
    InvalidInput { detail: String },
}

impl PathFailure {
    /// Reason code of the check and scan outputs.
    pub fn code(&self) -> &'static str {
        match self {
            PathFailure::Unreachable { .. } => "unreachable",
            PathFailure::JointLimit { .. } => "joint_limit",
            PathFailure::JointSpeed { .. } => "joint_speed",
            PathFailure::ConfigurationJump { .. } => "configuration_jump",
            PathFailure::Singularity { .. } => "singularity",
            PathFailure::TooSlow { .. } => "too_slow",
            PathFailure::InvalidInput { .. } => "invalid_input",
        }
    }

    /// Human-readable detail: axis, value, limit, path position.
    pub fn detail(&self) -> String {
        // `Fixed`: the text of std's `{:.N}`, faster (a rejected row's detail is written for
        // every placement the quick check refuses).
        use ps_model::decimal::Fixed;
        match self {
            PathFailure::Unreachable { point, s, position } => {
                let (s, [x, y, z]) = (Fixed(*s), position.map(Fixed));
                format!("path point {point} (s = {s:.4} m) at ({x:.4}, {y:.4}, {z:.4}) m")
            }
            PathFailure::JointLimit {
                point,
                s,
                axis,
                value,
                lower,
                upper,
            } => format!(
                "axis {} = {:.2} deg outside [{:.2}, {:.2}] deg at path point {point} (s = {:.4} m)",
                axis + 1,
                Fixed(value.to_degrees()),
                Fixed(lower.to_degrees()),
                Fixed(upper.to_degrees()),
                Fixed(*s)
            ),
            PathFailure::JointSpeed {
                point,
                s,
                axis,
                value,
                limit,
            } => format!(
                "axis {} speed {:.2} deg/s above limit {:.2} deg/s at sample {point} (s = {:.4} m)",
                axis + 1,
                Fixed(value.to_degrees()),
                Fixed(limit.to_degrees()),
                Fixed(*s)
            ),
            PathFailure::ConfigurationJump { point, s, axis, step } => {
                format!(
                    "axis {} jumps {:.2} deg at path point {point} (s = {:.4} m)",
                    axis + 1,
                    Fixed(step.to_degrees()),
                    Fixed(*s)
                )
            }
            PathFailure::Singularity { point, s, kind } => {
                format!("{kind} singularity at path point {point} (s = {:.4} m)", Fixed(*s))
            }
            PathFailure::TooSlow { point, s, cause } => {
                format!("at path point {point} (s = {:.4} m): {cause}", Fixed(*s))
            }
            PathFailure::InvalidInput { detail } => detail.clone(),
        }
    }
}

/// Per-thread buffers of motion planning, reused from placement to placement (no allocation
/// once warm).
#[derive(Clone, Debug, Default)]
pub struct MotionWorkspace {
    dof: usize,
    // Timing grid
    pub grid_s: Vec<f64>,
    pub grid_q: Vec<f64>,
    grid_dq: Vec<f64>,
    grid_ddq: Vec<f64>,
    grid_x: Vec<f64>,
    grid_xlim: Vec<f64>,
    grid_t: Vec<f64>,
    /// The path speed `√ṡ²` at every grid node once the profile is final (the node times and
    /// the samples take each node's root from here instead of one per use).
    grid_v: Vec<f64>,
    /// First and last grid node of every stop-to-stop stretch (the TCP stops at both).
    grid_stops: Vec<(usize, usize)>,
    // Samples at the controller period
    pub t: Vec<f64>,
    pub s: Vec<f64>,
    /// Path speed ṡ (m/s) = TCP speed.
    pub sd: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
    tmp: Vec<f64>,
    /// The IK solution at the end of the joint move being gridded (see [`crate::joint_move`]).
    joint_end: Vec<f64>,
    // Torque-limited timing: τ = A s̈ + B ṡ² + G at every grid node (node-major, axis-minor).
    torque_a: Vec<f64>,
    torque_b: Vec<f64>,
    torque_g: Vec<f64>,
    torque_zeros: Vec<f64>,
    // The axes' path derivatives `C q'`, `C q''` (node-major) and one node's scratch values.
    torque_dq: Vec<f64>,
    torque_ddq: Vec<f64>,
    torque_scratch: Vec<f64>,
    dynamics: Option<ps_dynamics::DynamicsData>,
    // Jerk limiting: the profile before a round, and the concave pass's buffers.
    jerk_before: Vec<f64>,
    jerk_buffers: crate::jerk::JerkBuffers,
    /// Per stretch: the last jerk round left it unchanged, so later rounds skip it.
    jerk_settled: Vec<bool>,
    /// Tests: run every jerk round on every stretch (the code the skip replaced), and count the
    /// stretches the skip saved.
    #[cfg(test)]
    jerk_every_stretch: bool,
    #[cfg(test)]
    jerk_stretches_skipped: usize,
    bounds_cache: BoundsCache,
    /// The joint acceleration bounds of every grid node as [`JointAccelCoefficients`].
    accel_coefficients: JointAccelCoefficients,
}

/// The last [`MotionPlanner::accel_bounds`] of every grid node with the `ṡ²` it was computed at
/// (as bits). Once the torque terms are set the bounds are a pure function of (node, `ṡ²`), and
/// the passes ask a node again at an unchanged `ṡ²` (the limit curve, then the forward and
/// backward passes, which lower few nodes), so a hit returns the very same values.
#[derive(Clone, Debug, Default)]
struct BoundsCache {
    entries: Vec<Option<(u64, (f64, f64))>>,
}

impl BoundsCache {
    /// Forgets every entry, for a profile of `m` nodes.
    fn reset(&mut self, m: usize) {
        self.entries.clear();
        self.entries.resize(m, None);
    }
}

impl MotionWorkspace {
    pub fn dof(&self) -> usize {
        self.dof
    }
    pub fn samples(&self) -> usize {
        self.t.len()
    }
    pub fn sample(&self, k: usize) -> (&[f64], &[f64], &[f64]) {
        let r = k * self.dof..(k + 1) * self.dof;
        (&self.q[r.clone()], &self.qd[r.clone()], &self.qdd[r])
    }
    /// Cycle time (s).
    pub fn cycle_time(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }
}

/// A path with everything needed to time it on one robot: immutable, shared by threads.
#[derive(Clone, Debug)]
pub struct MotionPlanner<'a> {
    pub path: &'a GeometricPath,
    pub ik: &'a ArmIk,
    pub limits: &'a JointLimits,
    /// Inverse of the TCP in the flange frame.
    pub flange_in_tcp: Pose,
    pub options: MotionOptions,
    /// The timing grid (placement-independent): path positions and stretch ranges between stops.
    grid_s: Vec<f64>,
    /// The TCP pose in the work-object frame at every node of `grid_s` (placement-independent,
    /// so computed once, not per placement).
    grid_tcp_in_wobj: Vec<Pose>,
    /// The programmed path speed (m/s) at every node of `grid_s` ([`GeometricPath::speed_limit_at`],
    /// placement-independent, so looked up once, not per placement).
    grid_speed_limit: Vec<f64>,
    /// Per node of `grid_s`: which of the path's first [`NODE_ROTATION_CLASSES`] distinct TCP
    /// rotations (bitwise) its pose has, or [`NO_ROTATION_CLASS`] for one beyond those; the
    /// placement-independent half of [`NodeTargets`]'s search for a node's rotation products.
    grid_rotation_class: Vec<u8>,
    stretches: Vec<(usize, usize)>,
    /// Motor torque limits of the timing (`torque_policy` SlowDown), if given.
    torque: Option<&'a TorqueLimits>,
    /// Per grid node inside or at the end of a joint move (MoveJ): the move's first and last
    /// node; empty when the path has none.
    joint_nodes: Vec<Option<(usize, usize)>>,
    /// The IK seed of the path's first point (each axis takes the turn nearest it), e.g. from a
    /// RAPID robtarget's confdata; zeros when `None`.
    start_seed: Option<Vec<f64>>,
}

/// The IK targets of one placement's timing nodes. For an OPW arm a node's target, the OPW
/// flange in the OPW base, is `frame ∘ tcp_in_wobj ∘ tail` with the placement's constant frames
/// folded once: `frame = base_in_opw_base ∘ wobj_in_base`, `tail = flange_in_tcp ∘
/// opw_flange_in_tip` (the same pose as [`MotionPlanner::solve_pose`]'s products, to within
/// rounding: a few 1e-16 m and rad). For other arms it is the tip pose `(wobj_in_base ∘
/// tcp_in_wobj) ∘ flange_in_tcp` of `solve_pose`, to the last bit. The rotation, and the
/// rotated offset `(frame.rotation * tcp rotation) * tail.translation`, depend only on the TCP
/// rotation, so they are kept for the last few TCP rotations (bitwise): along constant tool
/// orientation a node then costs one rotation of a vector instead of the pose products. (The
/// path's slerp gives a handful of last-bit variants of one orientation, alternating: hence
/// several entries.)
struct NodeTargets<'p> {
    wobj_in_base: &'p Pose,
    /// The OPW solver when the targets are OPW flange poses.
    opw: Option<&'p OpwSolver>,
    frame: Pose,
    tail: Pose,
    entries: [Option<RotationProducts>; NODE_TARGET_ROTATIONS],
    /// The products of each rotation class of the planner's nodes (see
    /// [`MotionPlanner::grid_rotation_class`]), computed at its first node.
    classes: [Option<RotationProducts>; NODE_ROTATION_CLASSES],
    /// The entry used last (looked at first) and the one to replace next.
    last: usize,
    next: usize,
    /// For an OPW arm: the targets of nodes `lanes_first..lanes_first + OPW_LANES`, their
    /// seed-independent IK prepared together (see [`OpwSolver::prepare_lanes`]).
    lanes: OpwLanes,
    lanes_first: usize,
}

/// TCP rotations whose products [`NodeTargets`] keeps (the bundled ISO cube has 14 bitwise
/// variants of its one orientation, most nodes use a few of them).
const NODE_TARGET_ROTATIONS: usize = 8;

/// Distinct TCP rotations of a path whose nodes get a class of their own (the bundled ISO cube
/// has 14); nodes with further rotations take [`NodeTargets`]'s search.
const NODE_ROTATION_CLASSES: usize = 32;

/// The class of a node whose rotation is not among the first [`NODE_ROTATION_CLASSES`].
const NO_ROTATION_CLASS: u8 = u8::MAX;

/// Per pose: the index of its rotation among the first [`NODE_ROTATION_CLASSES`] distinct
/// rotations (bit for bit) in order of appearance, else [`NO_ROTATION_CLASS`].
fn rotation_classes(poses: &[Pose]) -> Vec<u8> {
    let mut distinct: Vec<&Matrix3<f64>> = Vec::with_capacity(NODE_ROTATION_CLASSES);
    let mut classes = Vec::with_capacity(poses.len());
    let mut previous = NO_ROTATION_CLASS;
    for p in poses {
        // Neighbouring nodes mostly share their rotation: the previous node's class first.
        let same_as_previous = distinct
            .get(previous as usize)
            .is_some_and(|r| NodeTargets::same_bits(r, &p.rotation));
        if !same_as_previous {
            previous = match distinct.iter().position(|r| NodeTargets::same_bits(r, &p.rotation)) {
                Some(k) => k as u8,
                None if distinct.len() < NODE_ROTATION_CLASSES => {
                    distinct.push(&p.rotation);
                    (distinct.len() - 1) as u8
                }
                None => NO_ROTATION_CLASS,
            };
        }
        classes.push(previous);
    }
    classes
}

/// The products of one TCP rotation (see [`NodeTargets`]).
#[derive(Clone, Copy)]
struct RotationProducts {
    tcp_rotation: Matrix3<f64>,
    /// `(frame.rotation * tcp_rotation) * tail.translation`, and the target's rotation
    /// `(frame.rotation * tcp_rotation) * tail.rotation`.
    offset: Vector3<f64>,
    rotation: Matrix3<f64>,
}

impl<'p> NodeTargets<'p> {
    fn new(ik: &'p ArmIk, wobj_in_base: &'p Pose, flange_in_tcp: &Pose) -> Self {
        let (opw, frame, tail) = match ik {
            ArmIk::Opw(opw) => (
                Some(opw),
                opw.base_in_opw_base().compose(wobj_in_base),
                flange_in_tcp.compose(opw.opw_flange_in_tip()),
            ),
            ArmIk::Numerical { .. } => (None, *wobj_in_base, *flange_in_tcp),
        };
        NodeTargets {
            wobj_in_base,
            opw,
            frame,
            tail,
            entries: [None; NODE_TARGET_ROTATIONS],
            classes: [None; NODE_ROTATION_CLASSES],
            last: 0,
            next: 0,
            lanes: OpwLanes::default(),
            lanes_first: usize::MAX,
        }
    }

    fn same_bits(a: &Matrix3<f64>, b: &Matrix3<f64>) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// The products of `tcp_rotation`, from the entries or computed (replacing the oldest).
    #[inline]
    fn products(&mut self, tcp_rotation: &Matrix3<f64>) -> RotationProducts {
        if let Some(e) = self.entries[self.last] {
            if Self::same_bits(&e.tcp_rotation, tcp_rotation) {
                return e;
            }
        }
        for (k, e) in self.entries.iter().enumerate() {
            if let Some(e) = e {
                if Self::same_bits(&e.tcp_rotation, tcp_rotation) {
                    self.last = k;
                    return *e;
                }
            }
        }
        let e = self.compute_products(tcp_rotation);
        self.entries[self.next] = Some(e);
        self.last = self.next;
        self.next = (self.next + 1) % NODE_TARGET_ROTATIONS;
        e
    }

    /// The products of `tcp_rotation` computed (no entry looked at or kept).
    #[inline]
    fn compute_products(&self, tcp_rotation: &Matrix3<f64>) -> RotationProducts {
        let head_rotation = self.frame.rotation * tcp_rotation;
        RotationProducts {
            tcp_rotation: *tcp_rotation,
            offset: head_rotation * self.tail.translation,
            rotation: head_rotation * self.tail.rotation,
        }
    }

    /// [`Self::at`] for a node of rotation class `class` (see
    /// [`MotionPlanner::grid_rotation_class`]): the products of the class once per placement, so
    /// the same bits as [`Self::at`] without its search through the entries.
    #[inline]
    fn at_node(&mut self, tcp_in_wobj: &Pose, class: u8) -> Pose {
        let Some(slot) = self.classes.get(class as usize) else {
            return self.at(tcp_in_wobj);
        };
        let e = match slot {
            Some(e) => *e,
            None => {
                let e = self.compute_products(&tcp_in_wobj.rotation);
                self.classes[class as usize] = Some(e);
                e
            }
        };
        self.target(&e, tcp_in_wobj)
    }

    /// The target for the TCP pose `tcp_in_wobj` from its rotation's products `e`.
    #[inline(always)]
    fn target(&self, e: &RotationProducts, tcp_in_wobj: &Pose) -> Pose {
        // Pose::compose's translation: rotation * translation + translation.
        let tcp_in_frame = self.frame.rotation * tcp_in_wobj.translation + self.frame.translation;
        Pose::new(e.rotation, e.offset + tcp_in_frame)
    }

    /// The target for the TCP pose `tcp_in_wobj`: the OPW flange in the OPW base for an OPW
    /// arm, else the tip (flange) pose in the base.
    #[inline]
    fn at(&mut self, tcp_in_wobj: &Pose) -> Pose {
        let e = self.products(&tcp_in_wobj.rotation);
        self.target(&e, tcp_in_wobj)
    }
}

impl<'a> MotionPlanner<'a> {
    /// Times the path within the motors' torque too (see [`TorqueLimits`]), when
    /// `options.torque_policy` is `SlowDown`.
    pub fn with_torque_limits(mut self, limits: &'a TorqueLimits) -> Result<Self, MotionError> {
        let n = self.limits.speed.len();
        if limits.model.dof() != n
            || [
                &limits.limit_nm,
                &limits.rotor_kg_m2,
                &limits.coulomb_nm,
                &limits.viscous_nm_s_per_rad,
            ]
            .iter()
            .any(|v| v.len() != n)
            || limits.stribeck.len() != n
            || limits
                .coupling
                .as_ref()
                .is_some_and(|(c, inv_t)| c.len() != n * n || inv_t.len() != n * n)
        {
            return Err(MotionError::Settings(format!(
                "torque limits for another robot (the planner has {n} axes)"
            )));
        }
        if self.options.torque_policy == SpeedPolicy::SlowDown {
            self.torque = Some(limits);
        }
        Ok(self)
    }

    /// Starts the path's IK nearest `seed` (rad, one value per joint) instead of zeros: each
    /// axis's turn at the first point is the one nearest the seed (how a RAPID robtarget's cf1,
    /// cf4, cf6 quadrants pick the turns of axes 1, 4, 6).
    pub fn with_start_seed(mut self, seed: &[f64]) -> Result<Self, MotionError> {
        if seed.len() != self.limits.speed.len() || !seed.iter().all(|v| v.is_finite()) {
            return Err(MotionError::Settings(format!(
                "start seed of {} values for {} axes (or not finite)",
                seed.len(),
                self.limits.speed.len()
            )));
        }
        self.start_seed = Some(seed.to_vec());
        Ok(self)
    }

    /// The planner of `path` for one robot. Refuses ([`MotionError::Settings`]) options out of
    /// range, limits of another joint count than the IK or not positive, a path without two
    /// stops; ([`MotionError::TooManySamples`]) a path whose [`estimate_samples_per_cycle`] is
    /// above [`MotionOptions::max_samples_per_cycle`]; and a timing grid above
    /// [`MAX_TIMING_NODES`].
    pub fn new(
        path: &'a GeometricPath,
        ik: &'a ArmIk,
        limits: &'a JointLimits,
        tcp_in_flange: &Pose,
        options: MotionOptions,
    ) -> Result<Self, MotionError> {
        options.validate()?;
        let dof = ik.dof();
        if limits.speed.len() != dof || limits.acceleration.len() != dof {
            return Err(MotionError::Settings(format!(
                "JointLimits has {} speed and {} acceleration limits, the robot {dof} joints",
                limits.speed.len(),
                limits.acceleration.len()
            )));
        }
        for (i, (&v, &a)) in limits.speed.iter().zip(&limits.acceleration).enumerate() {
            if !(v > 0.0 && a > 0.0) {
                return Err(MotionError::Settings(format!(
                    "axis {}: speed limit {v} rad/s and acceleration limit {a} rad/s² must be positive",
                    i + 1
                )));
            }
        }
        if path.stops.len() < 2 || path.pieces.is_empty() || !(path.length.is_finite() && path.length > 0.0) {
            return Err(MotionError::Settings(
                "the path has no length or fewer than two stops: build it with GeometricPath::new".into(),
            ));
        }
        let estimated_samples = estimate_samples_per_cycle(path, &options);
        if estimated_samples.is_nan() || estimated_samples > options.max_samples_per_cycle as f64 {
            return Err(MotionError::TooManySamples {
                estimated_samples,
                cap: options.max_samples_per_cycle,
                cycle_s: estimated_samples * options.dt,
                dt_s: options.dt,
            });
        }
        let too_many_nodes = |nodes: f64| {
            MotionError::Settings(format!(
                "the timing grid would have more than {nodes:.3e} nodes (path {:.4e} m, step {} m), above {MAX_TIMING_NODES}: shorten the path or raise MotionOptions::path_step_m",
                path.length, options.path_step_m
            ))
        };
        let mut grid_s = Vec::new();
        let mut stretches = Vec::new();
        let blends = blend_spans(path, options.path_step_m);
        let mut blend_cursor = 0;
        let mut stretch_s = Vec::new();
        let stops = &path.stops;
        let jerk = options.tcp_jerk_m_s3;
        for w in 0..stops.len() - 1 {
            let (a, b) = (stops[w], stops[w + 1]);
            let len = b - a;
            // Near each stop the S-curve starts with s = j t³ / 6: nodes every RAMP_NODE_TIME
            // of it resolve the jerk phase, until they are as far apart as the regular step.
            let mut near = vec![0.0];
            if jerk.is_finite() {
                for i in 1.. {
                    let d = jerk * (i as f64 * RAMP_NODE_TIME).powi(3) / 6.0;
                    if d - near[near.len() - 1] >= options.path_step_m || d >= 0.25 * len {
                        break;
                    }
                    if grid_s.len() + 2 * near.len() > MAX_TIMING_NODES {
                        return Err(too_many_nodes((grid_s.len() + 2 * near.len()) as f64));
                    }
                    near.push(d);
                }
            }
            let edge = near[near.len() - 1];
            let steps = ((len - 2.0 * edge) / options.path_step_m).ceil().max(2.0);
            let nodes = grid_s.len() as f64 + 2.0 * near.len() as f64 + steps;
            if nodes.is_nan() || nodes > MAX_TIMING_NODES as f64 {
                return Err(too_many_nodes(nodes));
            }
            let steps = steps as usize;
            // Each stretch has its own first node, so a stop appears twice (end of one stretch,
            // start of the next) and each side keeps its own path derivatives.
            let first = grid_s.len();
            stretch_s.clear();
            stretch_s.extend(near.iter().map(|d| a + d));
            for k in 1..steps {
                stretch_s.push(a + edge + (len - 2.0 * edge) * k as f64 / steps as f64);
            }
            stretch_s.extend(near.iter().rev().map(|d| b - d));
            refine_blends(&stretch_s, &blends, &mut blend_cursor, &mut grid_s, |nodes| {
                too_many_nodes(nodes as f64)
            })?;
            stretches.push((first, grid_s.len() - 1));
        }
        let joint_nodes = crate::joint_move::joint_nodes(path, &grid_s, &stretches);
        let grid_tcp_in_wobj: Vec<Pose> = grid_s.iter().map(|&s| path.pose_at(s)).collect();
        let grid_speed_limit = grid_s.iter().map(|&s| path.speed_limit_at(s)).collect();
        let grid_rotation_class = rotation_classes(&grid_tcp_in_wobj);
        Ok(MotionPlanner {
            path,
            ik,
            limits,
            flange_in_tcp: tcp_in_flange.inverse(),
            options,
            grid_s,
            grid_tcp_in_wobj,
            grid_speed_limit,
            grid_rotation_class,
            stretches,
            torque: None,
            joint_nodes,
            start_seed: None,
        })
    }

    /// The same planner (robot, limits, options, torque limits, start seed) for another path,
    /// e.g. a path with absolute joint targets placed at one placement ([`PathSpec::at_placement`]).
    ///
    /// [`PathSpec::at_placement`]: crate::PathSpec::at_placement
    pub fn for_path<'b>(&self, path: &'b GeometricPath) -> Result<MotionPlanner<'b>, MotionError>
    where
        'a: 'b,
    {
        let mut planner = MotionPlanner::new(
            path,
            self.ik,
            self.limits,
            &self.flange_in_tcp.inverse(),
            self.options.clone(),
        )?;
        planner.torque = self.torque;
        planner.start_seed = self.start_seed.clone();
        Ok(planner)
    }

    /// The flange pose in the base frame that puts the TCP at path position `s`.
    #[inline]
    pub fn flange_target(&self, wobj_in_base: &Pose, s: f64) -> Pose {
        wobj_in_base.compose(&self.path.pose_at(s)).compose(&self.flange_in_tcp)
    }

    /// Solves IK at `s` near `seed` in the configured arm configuration (`tracking`: see
    /// [`ArmIk::solve_near`]).
    #[inline]
    pub fn solve_at(
        &self,
        wobj_in_base: &Pose,
        s: f64,
        point: usize,
        seed: &[f64],
        tracking: bool,
        q: &mut [f64],
    ) -> Result<ps_kinematics::Singularity, PathFailure> {
        self.solve_pose(wobj_in_base, &self.path.pose_at(s), s, point, seed, tracking, q)
    }

    /// [`Self::solve_at`] with the path's TCP pose at `s` in the work-object frame given.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn solve_pose(
        &self,
        wobj_in_base: &Pose,
        tcp_in_wobj: &Pose,
        s: f64,
        point: usize,
        seed: &[f64],
        tracking: bool,
        q: &mut [f64],
    ) -> Result<ps_kinematics::Singularity, PathFailure> {
        // The order of `flange_target`, so that the target is the same to the last bit.
        let target = wobj_in_base.compose(tcp_in_wobj).compose(&self.flange_in_tcp);
        self.ik
            .solve_near(&target, self.options.config, seed, tracking, q)
            .map_err(|e| self.path_failure(e, wobj_in_base, tcp_in_wobj, s, point))
    }

    /// Timing node `j`'s IK near `seed` at the placement of `targets`: the result of
    /// [`Self::solve_pose`] with the node's TCP pose, with fewer products (see [`NodeTargets`]):
    /// the same bits for a numerical arm, within 1e-12 rad for an OPW arm.
    #[inline]
    fn solve_node(
        &self,
        targets: &mut NodeTargets,
        j: usize,
        seed: &[f64],
        tracking: bool,
        q: &mut [f64],
    ) -> Result<ps_kinematics::Singularity, PathFailure> {
        let tcp_in_wobj = &self.grid_tcp_in_wobj[j];
        let s = self.grid_s[j];
        let result = match (
            targets.opw,
            <&[f64; 6]>::try_from(seed),
            <&mut [f64; 6]>::try_from(&mut *q),
        ) {
            (Some(opw), Ok(seed6), Ok(q6)) if LANES_GIVE_SCALAR_BITS => {
                // Node j and the next ones share the configuration: their geometry in lanes,
                // each node's turn choice from its seed in order (the same bits as solve_opw).
                let lane = match j.checked_sub(targets.lanes_first) {
                    Some(lane) if lane < OPW_LANES => lane,
                    _ => {
                        let last = self.grid_tcp_in_wobj.len() - 1;
                        for lane in 0..OPW_LANES {
                            let node = (j + lane).min(last);
                            targets.lanes.targets[lane] =
                                targets.at_node(&self.grid_tcp_in_wobj[node], self.grid_rotation_class[node]);
                        }
                        opw.prepare_lanes(&mut targets.lanes, self.options.config);
                        targets.lanes_first = j;
                        0
                    }
                };
                opw.finish_lane_into(&targets.lanes, lane, seed6, tracking, q6)
            }
            // A seed or output of the wrong length: solve_near says so.
            (Some(_), _, _) => return self.solve_pose(targets.wobj_in_base, tcp_in_wobj, s, j, seed, tracking, q),
            (None, _, _) => {
                let target = targets.at_node(tcp_in_wobj, self.grid_rotation_class[j]);
                self.ik.solve_near(&target, self.options.config, seed, tracking, q)
            }
        };
        result.map_err(|e| self.path_failure(e, targets.wobj_in_base, tcp_in_wobj, s, j))
    }

    /// The path failure of an IK failure at path position `s` (timing node or point `point`).
    fn path_failure(&self, e: IkFailure, wobj_in_base: &Pose, tcp_in_wobj: &Pose, s: f64, point: usize) -> PathFailure {
        match e {
            IkFailure::Unreachable => {
                let tcp = wobj_in_base.compose(tcp_in_wobj).translation;
                PathFailure::Unreachable {
                    point,
                    s,
                    position: [tcp.x, tcp.y, tcp.z],
                }
            }
            IkFailure::WrongLength { dof, seed, out } => PathFailure::InvalidInput {
                detail: format!("IK seed has {seed} and output {out} values, the robot {dof} joints"),
            },
            IkFailure::JointLimit { axis, value } => {
                let (lower, upper) = match self.ik {
                    ArmIk::Opw(o) => (o.lower[axis], o.upper[axis]),
                    ArmIk::Numerical { lower, upper, .. } => (lower[axis], upper[axis]),
                };
                PathFailure::JointLimit {
                    point,
                    s,
                    axis,
                    value,
                    lower,
                    upper,
                }
            }
        }
    }

    /// Times the path at the work-object pose and samples it into `ws`.
    pub fn plan(&self, wobj_in_base: &Pose, ws: &mut MotionWorkspace) -> Result<(), PathFailure> {
        let dof = self.limits.speed.len();
        ws.dof = dof;
        self.build_grid(wobj_in_base, ws)?;
        self.profile(ws)?;
        self.sample(wobj_in_base, ws)
    }

    fn build_grid(&self, wobj_in_base: &Pose, ws: &mut MotionWorkspace) -> Result<(), PathFailure> {
        let dof = ws.dof;
        let o = &self.options;
        ws.grid_s.clear();
        ws.grid_s.extend_from_slice(&self.grid_s);
        ws.grid_stops.clear();
        ws.grid_stops.extend_from_slice(&self.stretches);
        let m = ws.grid_s.len();
        ws.grid_q.resize(m * dof, 0.0);
        ws.tmp.clear();
        ws.tmp.resize(dof, 0.0);
        let first_seed = &mut ws.tmp[..];
        let mut targets = NodeTargets::new(self.ik, wobj_in_base, &self.flange_in_tcp);
        if let Some(start) = &self.start_seed {
            first_seed.copy_from_slice(start);
        }
        for j in 0..m {
            // Node j's row, solved in place; its seed is the previous row (no copies).
            let (done, rest) = ws.grid_q.split_at_mut(j * dof);
            let q = &mut rest[..dof];
            let seed: &[f64] = if j > 0 { &done[(j - 1) * dof..] } else { first_seed };
            if let (0, Some(start)) = (j, &self.path.start_joints_rad) {
                // A path starting at an absolute joint target starts at its joint values.
                if start.len() != dof {
                    return Err(PathFailure::InvalidInput {
                        detail: format!(
                            "the start jointtarget has {} values, the robot {dof} joints",
                            start.len()
                        ),
                    });
                }
                q.copy_from_slice(start);
                continue;
            }
            if let Some(&Some((a, b))) = self.joint_nodes.get(j) {
                // A joint move: the end's IK once (nearest the start), or the absolute joint
                // target's values, then straight in joint space; singular poses on the way do
                // not matter.
                let q_a = &done[a * dof..(a + 1) * dof];
                if j == a + 1 {
                    ws.joint_end.resize(dof, 0.0);
                    match self.path.absolute_joint_end_at(0.5 * (ws.grid_s[a] + ws.grid_s[b])) {
                        Some(end) if end.len() == dof => ws.joint_end.copy_from_slice(end),
                        Some(end) => {
                            return Err(PathFailure::InvalidInput {
                                detail: format!("a jointtarget has {} values, the robot {dof} joints", end.len()),
                            })
                        }
                        None => {
                            self.solve_at(wobj_in_base, ws.grid_s[b], b, q_a, false, &mut ws.joint_end)?;
                        }
                    }
                }
                let frac = (ws.grid_s[j] - ws.grid_s[a]) / (ws.grid_s[b] - ws.grid_s[a]);
                crate::joint_move::interpolate(q_a, &ws.joint_end, frac, q);
                continue;
            }
            let sing = self.solve_node(&mut targets, j, seed, j > 0, q)?;
            if sing.wrist || sing.shoulder {
                return Err(PathFailure::Singularity {
                    point: j,
                    s: ws.grid_s[j],
                    kind: sing.describe(),
                });
            }
            // The axes' steps all at once first (no branch per axis); the loop in axis order only
            // when one is too long, to name the first such axis.
            if j > 0 && any_step_above(q, seed, o.max_joint_step_rad) {
                for i in 0..dof {
                    let step = (q[i] - seed[i]).abs();
                    if step > o.max_joint_step_rad {
                        return Err(PathFailure::ConfigurationJump {
                            point: j,
                            s: ws.grid_s[j],
                            axis: i,
                            step,
                        });
                    }
                }
            }
        }
        // Path derivatives within each stop-to-stop stretch (the path may kink at stops).
        ws.grid_dq.resize(m * dof, 0.0);
        ws.grid_ddq.resize(m * dof, 0.0);
        for &(a, last) in &ws.grid_stops {
            let b = last + 1;
            central_differences(
                &ws.grid_s[a..b],
                &ws.grid_q[a * dof..b * dof],
                dof,
                &mut ws.grid_dq[a * dof..b * dof],
                &mut ws.grid_ddq[a * dof..b * dof],
            );
        }
        Ok(())
    }

    /// [`Self::accel_bounds`] through `cache` (see [`BoundsCache`]), inlined, with the common
    /// case (joint limits only, at a node of moving axes) evaluated in place: the same
    /// operations as `accel_bounds` there, so the same bits.
    #[inline(always)]
    fn accel_bounds_cached(&self, ws: &MotionWorkspace, cache: &mut BoundsCache, j: usize, x: f64) -> (f64, f64) {
        let key = x.to_bits();
        if let Some((k, bounds)) = cache.entries[j] {
            if k == key {
                return bounds;
            }
        }
        let coefficients = &ws.accel_coefficients;
        let bounds = if self.torque.is_none() && !coefficients.exact[j] {
            coefficients.bounds(ws.dof, j, self.tcp_accel_bounds(), x)
        } else {
            self.accel_bounds(ws, j, x)
        };
        cache.entries[j] = Some((key, bounds));
        bounds
    }

    /// The controller cap on the path acceleration, `[-a_tcp, a_tcp]`.
    #[inline(always)]
    fn tcp_accel_bounds(&self) -> (f64, f64) {
        (-self.options.tcp_acceleration_m_s2, self.options.tcp_acceleration_m_s2)
    }

    /// Feasible path acceleration interval at node `j` and `x = ṡ²`; `lo > hi` when none.
    #[inline(never)]
    fn accel_bounds(&self, ws: &MotionWorkspace, j: usize, x: f64) -> (f64, f64) {
        let dof = ws.dof;
        let margin = self.options.limit_margin;
        let tcp = self.tcp_accel_bounds();
        let coefficients = &ws.accel_coefficients;
        let mut bounds = if coefficients.exact[j] {
            let r = j * dof..(j + 1) * dof;
            let Some(bounds) = joint_accel_bounds(
                tcp,
                &ws.grid_dq[r.clone()],
                &ws.grid_ddq[r],
                x,
                &self.limits.acceleration,
                margin,
            ) else {
                return (1.0, -1.0);
            };
            bounds
        } else {
            coefficients.bounds(dof, j, tcp, x)
        };
        if let Some(tl) = self.torque {
            let speed = x.sqrt();
            for i in 0..dof {
                let k = j * dof + i;
                let a = ws.torque_a[k];
                let b = ws.torque_b[k] * x + ws.torque_g[k];
                let tmax = tl.limit_nm[i] * margin - tl.friction_bound_nm(i, ws.torque_dq[k] * speed);
                if !narrow(&mut bounds, a, b, tmax) {
                    return (1.0, -1.0);
                }
            }
        }
        let (lo, hi) = bounds;
        (lo, hi)
    }

    /// The torque terms `A, B, G` of every grid node on the axes (see [`TorqueLimits`]): three
    /// inverse dynamics calls per node, then the coupling and the rotor inertia.
    fn torque_terms(&self, tl: &TorqueLimits, ws: &mut MotionWorkspace) -> Result<(), PathFailure> {
        let dof = ws.dof;
        let m = ws.grid_s.len();
        for v in [
            &mut ws.torque_a,
            &mut ws.torque_b,
            &mut ws.torque_g,
            &mut ws.torque_dq,
            &mut ws.torque_ddq,
        ] {
            v.resize(m * dof, 0.0);
        }
        ws.torque_scratch.resize(dof, 0.0);
        let data = ws.dynamics.get_or_insert_with(|| tl.model.new_data());
        ws.torque_zeros.resize(dof, 0.0);
        let zero = &ws.torque_zeros;
        let no_gravity = nalgebra::Vector3::zeros();
        let fail = |e: ps_dynamics::DynamicsError| PathFailure::InvalidInput { detail: e.to_string() };
        for j in 0..m {
            let r = j * dof..(j + 1) * dof;
            let (q, dq, ddq) = (&ws.grid_q[r.clone()], &ws.grid_dq[r.clone()], &ws.grid_ddq[r.clone()]);
            ps_dynamics::rnea_with_gravity(&tl.model, data, q, zero, dq, &no_gravity, &mut ws.torque_a[r.clone()])
                .map_err(fail)?;
            ps_dynamics::rnea_with_gravity(&tl.model, data, q, dq, ddq, &no_gravity, &mut ws.torque_b[r.clone()])
                .map_err(fail)?;
            ps_dynamics::rnea_with_gravity(
                &tl.model,
                data,
                q,
                zero,
                zero,
                &tl.model.gravity_in_base,
                &mut ws.torque_g[r.clone()],
            )
            .map_err(fail)?;
            ws.torque_dq[r.clone()].copy_from_slice(&ws.grid_dq[r.clone()]);
            ws.torque_ddq[r.clone()].copy_from_slice(&ws.grid_ddq[r.clone()]);
            tl.to_axes(
                &mut ws.torque_a[r.clone()],
                &mut ws.torque_b[r.clone()],
                &mut ws.torque_g[r.clone()],
                &mut ws.torque_dq[r.clone()],
                &mut ws.torque_ddq[r],
                &mut ws.torque_scratch,
            );
        }
        Ok(())
    }

    fn profile(&self, ws: &mut MotionWorkspace) -> Result<(), PathFailure> {
        if let Some(tl) = self.torque {
            self.torque_terms(tl, ws)?;
        }
        let dof = ws.dof;
        let m = ws.grid_s.len();
        let margin = self.options.limit_margin;
        ws.accel_coefficients
            .prepare(dof, &ws.grid_dq, &ws.grid_ddq, &self.limits.acceleration, margin);
        ws.grid_xlim.resize(m, 0.0);
        let mut cache = std::mem::take(&mut ws.bounds_cache);
        cache.reset(m);
        let slow_down = self.options.policy == SpeedPolicy::SlowDown;
        for j in 0..m {
            // `ws.grid_s` is a copy of `self.grid_s` (build_grid): the same node, so the same speed.
            let v = self.grid_speed_limit[j];
            let mut x = if slow_down {
                speed_limit_sq(v, &ws.grid_dq[j * dof..(j + 1) * dof], &self.limits.speed, margin)
            } else {
                v * v
            };
            if !x.is_finite() {
                // vmax with no joint moving along the path: bounded by acceleration below.
                x = 1e6;
            }
            let (lo, hi) = self.accel_bounds_cached(ws, &mut cache, j, x);
            if lo > hi {
                // Largest x with a feasible acceleration (x = 0 always is).
                let (mut a, mut b) = (0.0, x);
                for _ in 0..40 {
                    let mid = 0.5 * (a + b);
                    let (l, h) = self.accel_bounds_cached(ws, &mut cache, j, mid);
                    if l <= h {
                        a = mid;
                    } else {
                        b = mid;
                    }
                }
                x = a;
            }
            ws.grid_xlim[j] = x;
        }
        ws.bounds_cache = cache;
        for &(a, b) in &ws.grid_stops {
            ws.grid_xlim[a] = 0.0;
            ws.grid_xlim[b] = 0.0;
        }
        ws.grid_x.clear();
        ws.grid_x.extend_from_slice(&ws.grid_xlim);
        self.acceleration_passes(ws);
        if self.options.tcp_jerk_m_s3.is_finite() {
            self.limit_jerk(ws);
        }
        // Time at the nodes.
        ws.grid_v.clear();
        ws.grid_v.extend(ws.grid_x.iter().map(|x| x.sqrt()));
        ws.grid_t.clear();
        ws.grid_t.push(0.0);
        for j in 0..m - 1 {
            let ds = ws.grid_s[j + 1] - ws.grid_s[j];
            if ds == 0.0 {
                // The duplicated node of a stop.
                ws.grid_t.push(ws.grid_t[j]);
                continue;
            }
            let v = ws.grid_v[j] + ws.grid_v[j + 1];
            if v < 2.0 * MIN_PATH_SPEED_M_S {
                // The more permissive of the two nodes holds the binding limit.
                let k = if ws.grid_xlim[j] >= ws.grid_xlim[j + 1] {
                    j
                } else {
                    j + 1
                };
                return Err(PathFailure::TooSlow {
                    point: k,
                    s: ws.grid_s[k],
                    cause: format!(
                        "the path speed drops to {:.3e} m/s, the TCP would stop mid-path; bound by {}",
                        0.5 * v,
                        self.binding_limit(ws, k)
                    ),
                });
            }
            let t = ws.grid_t[j] + 2.0 * ds / v;
            ws.grid_t.push(t);
        }
        // Joint limits can slow a placement far below the estimate of `new`.
        let total = ws.grid_t.last().copied().unwrap_or(0.0);
        let samples = total / self.options.dt;
        if samples.is_nan() || samples > self.options.max_samples_per_cycle as f64 {
            let k = (0..m)
                .filter(|&j| ws.grid_xlim[j] > 0.0)
                .min_by(|&a, &b| ws.grid_x[a].total_cmp(&ws.grid_x[b]))
                .unwrap_or(0);
            return Err(PathFailure::TooSlow {
                point: k,
                s: ws.grid_s[k],
                cause: format!(
                    "the cycle takes {total:.4e} s, {samples:.3e} samples at dt = {} s, above the cap of {} (MotionOptions::max_samples_per_cycle); the slowest point is bound by {}",
                    self.options.dt,
                    self.options.max_samples_per_cycle,
                    self.binding_limit(ws, k)
                ),
            });
        }
        Ok(())
    }

    /// The second-order forward-backward pass on `ws.grid_x` (which it only lowers): forward
    /// with the largest feasible `s̈`, backward with the largest feasible deceleration.
    fn acceleration_passes(&self, ws: &mut MotionWorkspace) {
        self.acceleration_passes_where_changed(ws, None);
    }

    /// [`Self::acceleration_passes`], checking (with `before`, the profile after the last full
    /// passes) only the nodes that have changed since: a constraint between unchanged nodes
    /// still holds, and lowering the far end of one keeps it.
    /// Returns the most any node was lowered (m²/s²).
    fn acceleration_passes_where_changed(&self, ws: &mut MotionWorkspace, before: Option<&[f64]>) -> f64 {
        let m = ws.grid_s.len();
        let mut lowered: f64 = 0.0;
        let mut cache = std::mem::take(&mut ws.bounds_cache);
        // The profile out of `ws` while the passes run (the bounds read the path derivatives and
        // torque terms, never `grid_x`), so that it and the nodes' positions are plain slices
        // of `m` values: no bounds check per node.
        let mut profile = std::mem::take(&mut ws.grid_x);
        let (x, s) = (&mut profile[..m], &ws.grid_s[..m]);
        let before = before.map(|b| &b[..m]);
        let changed = |x: &[f64], j: usize| before.is_none_or(|b| x[j] != b[j]);
        // How far a pass lowers a node, taken only where it does (`x_old > reach`): elsewhere
        // `x_old - reach` is not positive or NaN and leaves `lowered` (from 0 up) as it is, but
        // for the sign of a zero, which the caller's comparison does not see.
        let record = |lowered: &mut f64, x_old: f64, reach: f64| {
            if x_old > reach {
                *lowered = lowered.max(x_old - reach);
            }
        };
        // Forward pass. Where the velocity terms (q'' ṡ², B ṡ²) leave only decelerations
        // feasible (hi < 0), the TCP must slow down: holding its speed would break the limit.
        for j in 0..m - 1 {
            if !changed(x, j) {
                continue;
            }
            let ds = s[j + 1] - s[j];
            let (lo, hi) = self.accel_bounds_cached(ws, &mut cache, j, x[j]);
            // An empty interval (a node above its limit curve by rounding): the limit curve
            // bounds the next node.
            let hi = if lo <= hi { hi } else { 0.0 };
            let reach = (x[j] + 2.0 * ds * hi).max(0.0);
            record(&mut lowered, x[j + 1], reach);
            x[j + 1] = x[j + 1].min(reach);
        }
        // Backward pass, likewise where only accelerations are feasible (lo > 0).
        for j in (0..m - 1).rev() {
            if !changed(x, j + 1) {
                continue;
            }
            let ds = s[j + 1] - s[j];
            let (lo, hi) = self.accel_bounds_cached(ws, &mut cache, j + 1, x[j + 1]);
            let lo = if lo <= hi { lo } else { 0.0 };
            let reach = (x[j + 1] - 2.0 * ds * lo).max(0.0);
            record(&mut lowered, x[j], reach);
            x[j] = x[j].min(reach);
        }
        ws.grid_x = profile;
        ws.bounds_cache = cache;
        lowered
    }

    /// Jerk limiting at every change of acceleration (see [`crate::jerk`]): rounds of the
    /// forward and backward jerk sweeps and the concave pass on every stretch, each followed by
    /// the acceleration passes (which restore any acceleration bound a lowered node may have
    /// left), until those passes lower no node by more than [`JERK_CONVERGED`] or after
    /// [`JERK_ROUNDS`]. Every pass only lowers `ṡ`, so speed limits stay met. A stretch that a
    /// round left bit for bit unchanged is skipped from then on (its next rounds would give the
    /// same bits again).
    fn limit_jerk(&self, ws: &mut MotionWorkspace) {
        let jerk = self.options.tcp_jerk_m_s3 * JERK_PLANNING_FRACTION;
        let mut x = std::mem::take(&mut ws.grid_x);
        let mut buf = std::mem::take(&mut ws.jerk_buffers);
        let top = x.iter().copied().fold(0.0, f64::max);
        let mut settled = std::mem::take(&mut ws.jerk_settled);
        settled.clear();
        settled.resize(ws.grid_stops.len(), false);
        for _ in 0..JERK_ROUNDS {
            ws.jerk_before.clear();
            ws.jerk_before.extend_from_slice(&x);
            let mut cache = std::mem::take(&mut ws.bounds_cache);
            for (&(a, b), &settled) in ws.grid_stops.iter().zip(&settled) {
                #[cfg(test)]
                let settled = settled && !ws.jerk_every_stretch;
                if settled {
                    #[cfg(test)]
                    {
                        ws.jerk_stretches_skipped += 1;
                    }
                    continue;
                }
                let s = &ws.grid_s[a..=b];
                crate::jerk::forward_sweep(s, &mut x[a..=b], jerk);
                crate::jerk::backward_sweep_and_concave_pass(
                    s,
                    &mut x[a..=b],
                    jerk,
                    |j, x_end| self.accel_bounds_cached(ws, &mut cache, a + j + 1, x_end).0,
                    &mut buf,
                );
            }
            ws.bounds_cache = cache;
            std::mem::swap(&mut ws.grid_x, &mut x);
            let before = std::mem::take(&mut ws.jerk_before);
            let lowered = self.acceleration_passes_where_changed(ws, Some(&before));
            std::mem::swap(&mut ws.grid_x, &mut x);
            // A stretch this round left bit for bit as it was gets the same input next round,
            // so the same output: it is settled. (Stretches do not reach each other: the passes
            // keep the stops at 0, which bounds both sides.)
            for (&(a, b), settled) in ws.grid_stops.iter().zip(settled.iter_mut()) {
                *settled = x[a..=b]
                    .iter()
                    .zip(&before[a..=b])
                    .all(|(x, b)| x.to_bits() == b.to_bits());
            }
            ws.jerk_before = before;
            // The jerk passes' bounds only loosen as the profile drops: when the acceleration
            // passes leave it (all but) unchanged, another round would change nothing.
            if lowered <= JERK_CONVERGED * top {
                break;
            }
        }
        ws.grid_x = x;
        ws.jerk_buffers = buf;
        ws.jerk_settled = settled;
    }

    /// Which limit bounds the path speed at node `j` most: the programmed speed, an axis's speed
    /// limit, or the acceleration limits.
    fn binding_limit(&self, ws: &MotionWorkspace, j: usize) -> String {
        let dof = ws.dof;
        let margin = self.options.limit_margin;
        let programmed = self.path.speed_limit_at(ws.grid_s[j]);
        let mut best = (
            programmed,
            format!("the programmed speed {programmed} m/s (raise --speed)"),
        );
        if self.options.policy == SpeedPolicy::SlowDown {
            for i in 0..dof {
                let d = ws.grid_dq[j * dof + i].abs();
                if d > 1e-12 {
                    let v = self.limits.speed[i] * margin / d;
                    if v < best.0 {
                        best = (
                            v,
                            format!(
                                "axis {}'s speed limit {} rad/s (check <limit velocity> in the URDF, rad/s)",
                                i + 1,
                                self.limits.speed[i]
                            ),
                        );
                    }
                }
            }
        }
        if ws.grid_xlim[j].sqrt() < 0.5 * best.0 {
            best.1 = format!(
                "the joint acceleration limits (check acceleration_limit_rad_s2 in the drives file) and the TCP acceleration {} m/s²",
                self.options.tcp_acceleration_m_s2
            );
        }
        if let Some(tl) = self.torque {
            // Gravity alone beyond a motor: no path speed helps.
            for i in 0..dof {
                let g = ws.torque_g[j * dof + i].abs();
                let available = tl.limit_nm[i] * margin - tl.friction_bound_nm(i, 0.0);
                if g > available {
                    return format!(
                        "axis {}'s motor: holding the arm there takes {g:.1} N·m at the joint side of the motor, the drive gives {available:.1} N·m (peak torque x ratio x efficiency, less friction)",
                        i + 1
                    );
                }
            }
            if ws.grid_xlim[j].sqrt() < 0.5 * best.0 {
                best.1 += " or the motors' peak torques (peak_torque_nm in the drives file)";
            }
        }
        best.1
    }

    fn sample(&self, wobj_in_base: &Pose, ws: &mut MotionWorkspace) -> Result<(), PathFailure> {
        let dof = ws.dof;
        let dt = self.options.dt;
        let total = ws.grid_t.last().copied().unwrap_or(0.0);
        let n = (total / dt).floor() as usize;
        // Drop a last regular sample closer than dt/100 to the end: the exact end follows.
        let n_regular = if total - n as f64 * dt < 0.01 * dt { n } else { n + 1 };
        // Every value below is written (no push per value).
        let count = n_regular + 1;
        ws.t.resize(count, 0.0);
        ws.s.resize(count, 0.0);
        ws.sd.resize(count, 0.0);
        ws.q.resize(count * dof, 0.0);
        let mut j = 0;
        ws.tmp.resize(2 * dof, 0.0);
        for k in 0..=n_regular {
            let t = if k < n_regular { k as f64 * dt } else { total };
            while j + 2 < ws.grid_t.len() && ws.grid_t[j + 1] <= t {
                j += 1;
            }
            let (s0, s1) = (ws.grid_s[j], ws.grid_s[j + 1]);
            let (v0, v1) = (ws.grid_v[j], ws.grid_v[j + 1]);
            let h = ws.grid_t[j + 1] - ws.grid_t[j];
            let a = if h > 0.0 { (v1 - v0) / h } else { 0.0 };
            let tau = (t - ws.grid_t[j]).clamp(0.0, h);
            let s = (s0 + v0 * tau + 0.5 * a * tau * tau).clamp(s0, s1);
            ws.t[k] = t;
            ws.s[k] = s;
            ws.sd[k] = if tau >= h { v1 } else { (v0 + a * tau).max(0.0) };
            // Joint values between two IK-solved grid nodes: cubic Hermite in s from the nodes'
            // values and path derivatives (error ~ ds^4, far below the IK tolerance on 4 mm).
            let hs = s1 - s0;
            let u = if hs > 0.0 { (s - s0) / hs } else { 0.0 };
            let (u2, u3) = (u * u, u * u * u);
            let (h00, h10, h01, h11) = (
                2.0 * u3 - 3.0 * u2 + 1.0,
                u3 - 2.0 * u2 + u,
                -2.0 * u3 + 3.0 * u2,
                u3 - u2,
            );
            let nodes = j * dof..(j + 2) * dof;
            hermite_row(
                &mut ws.q[k * dof..(k + 1) * dof],
                &ws.grid_q[nodes.clone()],
                &ws.grid_dq[nodes],
                [h00, h10, h01, h11],
                hs,
            );
        }
        let _ = wobj_in_base;
        let m = ws.t.len();
        ws.qd.resize(m * dof, 0.0);
        ws.qdd.resize(m * dof, 0.0);
        central_differences(&ws.t, &ws.q, dof, &mut ws.qd, &mut ws.qdd);
        if self.options.policy == SpeedPolicy::Reject {
            for k in 0..m {
                for i in 0..dof {
                    let v = ws.qd[k * dof + i].abs();
                    if v > self.limits.speed[i] {
                        return Err(PathFailure::JointSpeed {
                            point: k,
                            s: ws.s[k],
                            axis: i,
                            value: v,
                            limit: self.limits.speed[i],
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    /// The bundled IRB 1600's IK, joint limits (with its drive data) and tool.
    fn bundled_arm() -> (ArmIk, JointLimits, ps_model::Tool) {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let robot = ps_model::load_urdf(
            &repo.join("robots/irb1600/irb1600_10_12.urdf"),
            &ps_model::UrdfOptions::default(),
        )
        .unwrap();
        let drives = ps_model::Drives::load(&repo.join("robots/irb1600/irb1600_10_12.drives.toml"), &robot).unwrap();
        (
            ArmIk::for_robot(&robot),
            JointLimits::new(&robot, Some(&drives)),
            ps_model::Tool::bundled_default(),
        )
    }

    /// Skipping the stretches a jerk round left unchanged gives the bits of running every round
    /// on every stretch: the ISO cube on the bundled robot at placements across its reach and
    /// three speeds, every node's `ṡ²` and time and every sample; some rounds skip stretches.
    #[test]
    fn settled_stretches_skipped_give_the_bits_of_every_round() {
        let (ik, limits, tool) = bundled_arm();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mut planned, mut skipped) = (0, 0);
        for speed in [crate::Speed::Tcp(1.0), crate::Speed::Tcp(0.5), crate::Speed::Max] {
            let spec = crate::PathSpec::bundled_iso_cube().with_speed(speed);
            let path = GeometricPath::new(&spec).unwrap();
            let planner =
                MotionPlanner::new(&path, &ik, &limits, &tool.tcp_in_flange, MotionOptions::default()).unwrap();
            for k in 0..60 {
                let at = [
                    0.45 + 0.1 * (k % 5) as f64,
                    -0.6 + 0.3 * ((k / 5) % 5) as f64,
                    0.2 + 0.25 * (k / 25) as f64,
                ];
                let wobj = crate::work_object_pose(at, 0.0);
                let (mut fast, mut reference) = (MotionWorkspace::default(), MotionWorkspace::default());
                reference.jerk_every_stretch = true;
                let (a, b) = (planner.plan(&wobj, &mut fast), planner.plan(&wobj, &mut reference));
                assert_eq!(a.is_ok(), b.is_ok(), "{at:?}");
                if a.is_err() {
                    continue;
                }
                planned += 1;
                skipped += fast.jerk_stretches_skipped;
                assert_eq!(reference.jerk_stretches_skipped, 0);
                assert_eq!(bits(&fast.grid_x), bits(&reference.grid_x), "{at:?}");
                assert_eq!(bits(&fast.grid_t), bits(&reference.grid_t), "{at:?}");
                assert_eq!(bits(&fast.q), bits(&reference.q), "{at:?}");
            }
        }
        assert!(
            planned > 20 && skipped > 0,
            "{planned} planned, {skipped} stretches skipped"
        );
    }

    /// [`NodeTargets::at_node`] (the products of each rotation class once) gives the bits of
    /// [`NodeTargets::at`] (the search through the last rotations): the ISO cube's timing nodes
    /// (a few bitwise variants of one orientation), then poses of more distinct rotations than
    /// there are classes, interleaved with the cube's (nodes without a class), at two placements.
    #[test]
    fn node_targets_by_class_give_the_bits_of_the_search() {
        let (ik, limits, tool) = bundled_arm();
        let path = GeometricPath::new(&crate::PathSpec::bundled_iso_cube()).unwrap();
        let planner = MotionPlanner::new(&path, &ik, &limits, &tool.tcp_in_flange, MotionOptions::default()).unwrap();
        let mut poses = planner.grid_tcp_in_wobj.clone();
        let cube = poses.clone();
        for (k, p) in cube.iter().enumerate().take(3 * NODE_ROTATION_CLASSES) {
            poses.push(Pose::from_xyz_rpy(
                [0.01 * k as f64, 0.02, 0.3],
                [0.1, 0.002 * k as f64, -0.3],
            ));
            poses.push(*p);
        }
        let classes = rotation_classes(&poses);
        assert_eq!(classes[..cube.len()], planner.grid_rotation_class[..]);
        assert!(classes.contains(&NO_ROTATION_CLASS));
        let bits = |p: &Pose| {
            p.rotation
                .iter()
                .chain(p.translation.iter())
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        for wobj in [
            crate::work_object_pose([0.7, -0.2, 0.4], 0.3),
            crate::work_object_pose([0.5, 0.4, 0.1], -1.2),
        ] {
            let mut by_class = NodeTargets::new(&ik, &wobj, &planner.flange_in_tcp);
            let mut searched = NodeTargets::new(&ik, &wobj, &planner.flange_in_tcp);
            for (p, &class) in poses.iter().zip(&classes) {
                assert_eq!(bits(&by_class.at_node(p, class)), bits(&searched.at(p)));
            }
        }
    }

    /// [`any_step_above`] is the loop over the axes it replaces (true when some axis steps
    /// further than the limit): random rows of 1 to 8 axes with NaN and infinite values.
    #[test]
    fn any_step_above_is_the_loop_over_the_axes() {
        let mut rng = SmallRng::seed_from_u64(0x6a09_e667_f3bc_c908);
        let mut value = move || match rng.random_range(0..40) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            _ => rng.random::<f64>() * 2.0 - 1.0,
        };
        let mut above = 0;
        for case in 0..20_000 {
            let dof = 1 + case % 8;
            let q: Vec<f64> = (0..dof).map(|_| value()).collect();
            let seed: Vec<f64> = (0..dof).map(|_| 0.3 * value()).collect();
            let max_step = 0.4 + value().abs();
            let reference = (0..dof).any(|i| (q[i] - seed[i]).abs() > max_step);
            assert_eq!(any_step_above(&q, &seed, max_step), reference, "case {case}");
            above += reference as usize;
        }
        assert!(above > 1_000 && above < 19_000, "{above}");
    }

    /// [`hermite_row`] (six axes as arrays) gives the bits of the indexed loop it replaced, for
    /// six axes and others.
    #[test]
    fn hermite_row_gives_the_bits_of_the_indexed_loop() {
        let mut rng = SmallRng::seed_from_u64(0xbb67_ae85_84ca_a73b);
        let mut value = move || rng.random::<f64>() * 4.0 - 2.0;
        for case in 0..5_000 {
            let dof = [6, 6, 1, 5, 7][case % 5];
            let q: Vec<f64> = (0..2 * dof).map(|_| value()).collect();
            let dq: Vec<f64> = (0..2 * dof).map(|_| value()).collect();
            let basis = [value(), value(), value(), value()];
            let hs = 0.004 * value();
            let [h00, h10, h01, h11] = basis;
            let mut row = vec![0.0; dof];
            hermite_row(&mut row, &q, &dq, basis, hs);
            for i in 0..dof {
                let reference = h00 * q[i] + h10 * hs * dq[i] + h01 * q[dof + i] + h11 * hs * dq[dof + i];
                assert_eq!(row[i].to_bits(), reference.to_bits(), "case {case}");
            }
        }
    }

    /// The loop of [`narrow`]s that [`joint_accel_bounds`] replaces, early exit and all.
    fn narrow_loop(
        mut bounds: (f64, f64),
        dq: &[f64],
        ddq: &[f64],
        x: f64,
        acceleration: &[f64],
        margin: f64,
    ) -> Option<(f64, f64)> {
        for i in 0..dq.len() {
            if !narrow(&mut bounds, dq[i], ddq[i] * x, acceleration[i] * margin) {
                return None;
            }
        }
        Some(bounds)
    }

    /// The AVX build of the coefficients' loop gives the portable loop's bits: random nodes of
    /// 1 to 7 axes with zeros, tiny and huge path derivatives and limits that are not positive.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn accel_coefficients_avx_gives_the_portable_bits() {
        if !std::is_x86_feature_detected!("avx") {
            return;
        }
        let mut rng = SmallRng::seed_from_u64(0x9b05_688c_2b3e_6c1f);
        let mut next = move || rng.random::<f64>();
        for case in 0..3_000 {
            let dof = 1 + case % 7;
            let nodes = 1 + case % 50;
            let mut pick = |scale: f64| match (next() * 20.0) as usize {
                0 => 0.0,
                1 => -0.0,
                2 => (next() - 0.5) * 4e-12,
                3 => (next() - 0.5) * 1e300,
                4 => (next() - 0.5) * 1e-300,
                _ => (next() - 0.5) * scale,
            };
            let dq: Vec<f64> = (0..nodes * dof).map(|_| pick(20.0)).collect();
            let ddq: Vec<f64> = (0..nodes * dof).map(|_| pick(400.0)).collect();
            let acc: Vec<f64> = (0..dof)
                .map(|_| if next() < 0.05 { 0.0 } else { next() * 30.0 })
                .collect();
            let (mut w, mut r, mut exact) = (vec![0.0; nodes * dof], vec![0.0; nodes * dof], vec![false; nodes]);
            let (mut w_avx, mut r_avx, mut exact_avx) = (w.clone(), r.clone(), exact.clone());
            prepare_nodes(dof, &dq, &ddq, &acc, 0.98, &mut w, &mut r, &mut exact);
            // SAFETY: AVX checked above.
            unsafe { prepare_nodes_avx(dof, &dq, &ddq, &acc, 0.98, &mut w_avx, &mut r_avx, &mut exact_avx) };
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&w), bits(&w_avx), "case {case}");
            assert_eq!(bits(&r), bits(&r_avx), "case {case}");
            assert_eq!(exact, exact_avx, "case {case}");
        }
    }

    /// [`speed_limit_sq`] gives the bits of the division per axis it replaces: random nodes of
    /// 1 to 7 axes with path derivatives around the 1e-12 threshold, zeros, near ties between
    /// axes and with the programmed speed (quotients within a few ulps of each other, where the
    /// skip test must not skip), programmed speeds that are zero, negative, infinite or NaN.
    #[test]
    fn speed_limit_sq_gives_the_bits_of_the_division_per_axis() {
        let mut rng = SmallRng::seed_from_u64(0xbb67_ae85_84ca_a73b);
        let mut next = move || rng.random::<f64>();
        let (mut skipped_some, mut cases) = (0usize, 0usize);
        for case in 0..300_000 {
            let dof = 1 + case % 7;
            let margin = [0.98, 1.0, 0.5][case % 3];
            let speed: Vec<f64> = (0..dof).map(|_| 0.5 + 6.0 * next()).collect();
            let v = match (next() * 20.0) as usize {
                0 => 0.0,
                1 => -0.0,
                2 => f64::INFINITY,
                3 => f64::NAN,
                4 => -1.3 * next(),
                _ => 3.0 * next(),
            };
            let mut dq: Vec<f64> = (0..dof)
                .map(|_| match (next() * 12.0) as usize {
                    0 => 0.0,
                    1 => (next() - 0.5) * 4e-12,
                    2 => 1e-12,
                    _ => (next() - 0.5) * 10.0,
                })
                .collect();
            if next() < 0.3 && v.is_finite() && v != 0.0 {
                // An axis whose quotient ties the programmed speed to within a few ulps.
                let i = (next() * dof as f64) as usize;
                let tie = speed[i] * margin / v.abs();
                dq[i] = f64::from_bits(tie.to_bits().wrapping_add((next() * 7.0) as u64).wrapping_sub(3));
            }
            if next() < 0.3 && dof > 1 {
                // Two axes whose quotients tie to within a few ulps.
                let r = 1.0 + (next() * 5.0 - 2.0) * f64::EPSILON;
                dq[1] = dq[0] * speed[1] / speed[0] * r;
            }
            let want = speed_limit_sq_every_axis(v, &dq, &speed, margin);
            let got = speed_limit_sq(v, &dq, &speed, margin);
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "case {case}: v {v} dq {dq:?} speed {speed:?}"
            );
            // Divisions the fast loop skipped (the test would pass trivially without any).
            let mut slowest = v.abs();
            for (&d, &s) in dq.iter().zip(&speed) {
                let (d, allowed) = (d.abs(), s * margin);
                if d > 1e-12 {
                    if d * slowest * QUOTIENT_GUARD < allowed {
                        skipped_some += 1;
                    } else {
                        slowest = slowest.min(allowed / d);
                    }
                }
            }
            cases += dof;
        }
        assert!(skipped_some > cases / 5, "{skipped_some} of {cases}");
    }

    #[test]
    fn joint_accel_bounds_gives_the_bits_of_the_narrow_loop() {
        // Seeded, so the cases are the same every run.
        let mut rng = SmallRng::seed_from_u64(0x9e37_79b9_7f4a_7c15);
        let mut next = move || rng.random::<f64>();
        let mut kinds = [0usize; 3];
        for case in 0..200_000 {
            let dof = 1 + case % 7;
            let mut pick = |scale: f64| -> f64 {
                match (next() * 10.0) as usize {
                    // Exact zeros, values around the 1e-12 threshold and negative zero.
                    0 => 0.0,
                    1 => -0.0,
                    2 => (next() - 0.5) * 4e-12,
                    _ => (next() - 0.5) * scale,
                }
            };
            let dq: Vec<f64> = (0..dof).map(|_| pick(20.0)).collect();
            let ddq: Vec<f64> = (0..dof).map(|_| pick(400.0)).collect();
            let acc: Vec<f64> = (0..dof)
                .map(|_| if next() < 0.02 { 0.0 } else { next() * 30.0 })
                .collect();
            let x = if next() < 0.05 { 0.0 } else { next() * 4.0 };
            let tcp = 30.0 * next();
            let bounds = (-tcp, tcp);
            let want = narrow_loop(bounds, &dq, &ddq, x, &acc, 0.98);
            let got = joint_accel_bounds(bounds, &dq, &ddq, x, &acc, 0.98);
            let bits = |b: Option<(f64, f64)>| b.map(|(l, h)| (l.to_bits(), h.to_bits()));
            assert_eq!(
                bits(got),
                bits(want),
                "case {case}: dq {dq:?} ddq {ddq:?} acc {acc:?} x {x}"
            );
            kinds[match want {
                None => 0,
                Some((l, h)) if l > h => 1,
                Some(_) => 2,
            }] += 1;
        }
        // Each outcome occurs often: no limit met, an empty interval, a feasible one.
        assert!(kinds.iter().all(|&k| k > 1_000), "{kinds:?}");
    }

    /// [`JointAccelCoefficients`] against the loop of [`narrow`]s it replaces: nodes it marks
    /// `exact` are those where the loop's answer is not an interval of every axis (an axis with
    /// `|q'|` below the threshold, a limit that is not positive); at every other node each end of
    /// the interval is within `8 ε (w + |r x|)` of the loop's, the largest over the axes (both
    /// round `(±limit - q'' x) / q'` of one axis to within a few ulps of those terms), and the
    /// interval is empty exactly when the loop's is, but within that distance.
    #[test]
    fn accel_coefficients_bound_the_narrow_loop() {
        let mut rng = SmallRng::seed_from_u64(0x2545_f491_4f6c_dd1d);
        let mut next = move || rng.random::<f64>();
        let mut coefficients = JointAccelCoefficients::default();
        let (mut fast, mut empty, mut exact, mut moved) = (0usize, 0usize, 0usize, 0usize);
        let mut worst: f64 = 0.0;
        for case in 0..2_000 {
            let dof = [6, 6, 6, 1, 3, 7][case % 6];
            let nodes = 100;
            let mut pick = |scale: f64| -> f64 {
                match (next() * 200.0) as usize {
                    0 => 0.0,
                    1 => -0.0,
                    2 => (next() - 0.5) * 4e-12,
                    3..=50 => (next() - 0.5) * scale * 1e-4,
                    _ => (next() - 0.5) * scale,
                }
            };
            let dq: Vec<f64> = (0..nodes * dof).map(|_| pick(20.0)).collect();
            let ddq: Vec<f64> = (0..nodes * dof).map(|_| pick(400.0)).collect();
            let acc: Vec<f64> = (0..dof)
                .map(|_| if next() < 0.01 { 0.0 } else { next() * 30.0 })
                .collect();
            let margin = 0.98;
            coefficients.prepare(dof, &dq, &ddq, &acc, margin);
            for j in 0..nodes {
                let x = if next() < 0.05 { 0.0 } else { next() * 4.0 };
                let tcp = 30.0 * next();
                let r = j * dof..(j + 1) * dof;
                let want = narrow_loop((-tcp, tcp), &dq[r.clone()], &ddq[r.clone()], x, &acc, margin);
                // (The inputs are finite, so no node is exact for a value that is not.)
                let must_be_exact = (0..dof).any(|i| acc[i] * margin <= 0.0 || dq[j * dof + i].abs() < 1e-12);
                assert_eq!(coefficients.exact[j], must_be_exact, "case {case} node {j}");
                if must_be_exact {
                    exact += 1;
                    continue;
                }
                let (lo, hi) = want.expect("an interval where every axis moves and has a limit");
                let (l, h) = coefficients.bounds(dof, j, (-tcp, tcp), x);
                let tolerance = (0..dof)
                    .map(|i| {
                        let k = j * dof + i;
                        8.0 * f64::EPSILON * (coefficients.half_width[k] + (coefficients.slope[k] * x).abs())
                    })
                    .fold(0.0, f64::max);
                assert!((l - lo).abs() <= tolerance, "case {case} node {j}: lo {l} against {lo}");
                assert!((h - hi).abs() <= tolerance, "case {case} node {j}: hi {h} against {hi}");
                if (l > h) != (lo > hi) {
                    assert!((lo - hi).abs() <= 2.0 * tolerance, "case {case} node {j}");
                }
                if l.to_bits() != lo.to_bits() || h.to_bits() != hi.to_bits() {
                    moved += 1;
                    worst = worst.max((l - lo).abs().max((h - hi).abs()) / tolerance);
                }
                fast += 1;
                empty += usize::from(lo > hi);
            }
        }
        // Every kind of node occurs often, and the bits do move (so the bound is exercised).
        assert!(
            fast > 50_000 && empty > 5_000 && exact > 1_000 && moved > 1_000,
            "{fast} {empty} {exact} {moved}"
        );
        assert!(worst <= 1.0, "{worst}");
    }
}
