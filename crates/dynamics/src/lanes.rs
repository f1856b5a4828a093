//! RNEA of [`LANES`] samples at once, structure of arrays: every quantity is an array with one
//! value per sample ("lane"), and each step of [`crate::rnea::rnea_with_gravity`] is applied to all
//! lanes by the same scalar operation in the same order, which the compiler turns into packed SSE2
//! (or wider) instructions. Rust never contracts `a * b + c` into a fused multiply-add, so with
//! libm's joint sines and cosines every lane is the scalar RNEA's result bit for bit (tested
//! against it, for the bundled robot and for robots with rotated origins, general axes and
//! prismatic joints). The scan's path takes the sines and cosines on the lanes too
//! ([`sin_cos_lanes`], within 2 ulp of libm's): its torques agree with the scalar RNEA's within
//! 1e-14 of the sample's largest torque plus 1 N·m (1.8e-15 measured).
//!
//! Joints about a principal axis of an unrotated frame (all of the bundled robots') run on the
//! lanes; other joints ([`crate::rnea`]'s general form) run the scalar code once per lane at their
//! step, so any chain gives the scalar results. A six-joint chain about z, y, y, x, y, x (the
//! bundled robots) runs an unrolled copy of the same passes ([`lanes_zyyxyx`]; measured, callgrind,
//! the 100 mm scan: the kernel 229 -> 191 M instructions).

use crate::rnea::{check_lengths, forward_general, BodyDyn, DynamicsModel, JointFrame, Motion};
use crate::DynamicsError;
use nalgebra::{Matrix3, Vector3};
use ps_model::{JointKind, Pose};
use std::ops::{Add, Mul, Sub};

/// Samples evaluated together: a lane quantity is one AVX-512 register, two AVX or four SSE2
/// ones. Measured (callgrind, the 100 mm scan): eight lanes take 2.6 % fewer instructions of the
/// whole scan than four, the per-joint bookkeeping and the libm calls' set-up spread over more
/// samples.
pub const LANES: usize = 8;

/// One value per lane.
pub type LaneValues = [f64; LANES];

/// One f64 per lane; the operators act lane by lane (loops over the lanes, not
/// `std::array::from_fn`, whose closures the compiler sometimes kept out of line, compiled for
/// the baseline instructions whatever build of [`lanes`] called them: which it did changed with
/// unrelated code, and with it the kernel's instruction count by a third).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Lane([f64; LANES]);

impl Lane {
    #[inline(always)]
    fn splat(x: f64) -> Lane {
        Lane([x; LANES])
    }
}

impl Add for Lane {
    type Output = Lane;
    #[inline(always)]
    fn add(self, o: Lane) -> Lane {
        let mut r = self.0;
        for (r, o) in r.iter_mut().zip(&o.0) {
            *r += o;
        }
        Lane(r)
    }
}

impl Sub for Lane {
    type Output = Lane;
    #[inline(always)]
    fn sub(self, o: Lane) -> Lane {
        let mut r = self.0;
        for (r, o) in r.iter_mut().zip(&o.0) {
            *r -= o;
        }
        Lane(r)
    }
}

impl Mul for Lane {
    type Output = Lane;
    #[inline(always)]
    fn mul(self, o: Lane) -> Lane {
        let mut r = self.0;
        for (r, o) in r.iter_mut().zip(&o.0) {
            *r *= o;
        }
        Lane(r)
    }
}

/// Times a value common to all lanes (a model constant): `x * c` is `c * x` bit for bit.
impl Mul<f64> for Lane {
    type Output = Lane;
    #[inline(always)]
    fn mul(self, c: f64) -> Lane {
        let mut r = self.0;
        for r in r.iter_mut() {
            *r *= c;
        }
        Lane(r)
    }
}

/// A 3-vector per lane.
type V3 = [Lane; 3];

#[inline(always)]
fn add3(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a × b` in nalgebra's order of operations.
#[inline(always)]
fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `a × p` for a constant `p`.
#[inline(always)]
fn cross_const(a: &V3, p: &Vector3<f64>) -> V3 {
    [
        a[1] * p.z - a[2] * p.y,
        a[2] * p.x - a[0] * p.z,
        a[0] * p.y - a[1] * p.x,
    ]
}

/// `p × b` for a constant `p`.
#[inline(always)]
fn const_cross(p: &Vector3<f64>, b: &V3) -> V3 {
    [
        b[2] * p.y - b[1] * p.z,
        b[0] * p.z - b[2] * p.x,
        b[1] * p.x - b[0] * p.y,
    ]
}

/// `m v` in nalgebra's order (`gemv`: column 0 times `v.x`, plus column 1 times `v.y`, plus column
/// 2 times `v.z`).
#[inline(always)]
fn matrix_times(m: &Matrix3<f64>, v: &V3) -> V3 {
    let row = |i: usize| v[0] * m[(i, 0)] + v[1] * m[(i, 1)] + v[2] * m[(i, 2)];
    [row(0), row(1), row(2)]
}

/// `b`'s inertia about its centre of mass times `v` ([`crate::rnea`]'s `BodyDyn::inertia_times`).
/// A function always inlined rather than a closure: the closure was one out-of-line function
/// shared by the three builds of [`lanes`], compiled for the baseline instructions (SSE2) even
/// when the AVX-512 build called it (perf: 1 % of the scan; callgrind: 39 M instructions of the
/// 100 mm scan).
#[inline(always)]
fn inertia_times(b: &BodyDyn, v: &V3) -> V3 {
    if b.diagonal {
        let i = &b.inertia_com;
        [v[0] * i[(0, 0)], v[1] * i[(1, 1)], v[2] * i[(2, 2)]]
    } else {
        matrix_times(&b.inertia_com, v)
    }
}

/// Lane `l` of `v`.
#[inline(always)]
fn lane(v: &V3, l: usize) -> Vector3<f64> {
    Vector3::new(v[0].0[l], v[1].0[l], v[2].0[l])
}

#[inline(always)]
fn set_lane(v: &mut V3, l: usize, x: &Vector3<f64>) {
    for (c, x) in v.iter_mut().zip(x.iter()) {
        c.0[l] = *x;
    }
}

/// [`crate::rnea`]'s `rotate`: `R v` for the rotation about principal axis `A` by the angle of
/// sine `s`, cosine `c`.
#[inline(always)]
fn rotate<const A: usize>(s: Lane, c: Lane, v: &V3) -> V3 {
    let (j, l) = ((A + 1) % 3, (A + 2) % 3);
    let mut r = *v;
    r[j] = c * v[j] - s * v[l];
    r[l] = s * v[j] + c * v[l];
    r
}

/// `Rᵀ v` for the rotation of [`rotate`].
#[inline(always)]
fn rotate_back<const A: usize>(s: Lane, c: Lane, v: &V3) -> V3 {
    let (j, l) = ((A + 1) % 3, (A + 2) % 3);
    let mut r = *v;
    r[j] = c * v[j] + s * v[l];
    r[l] = c * v[l] - s * v[j];
    r
}

/// |q| (rad) up to which [`sin_cos_lanes`] computes on the lanes: 1,024 rad (163 turns) is far
/// beyond any joint's range, and the whole interval is inside the range the accuracy test covers
/// ([`SIN_COS_MAX_ULPS`]). Beyond it (and at a NaN or an infinity) a lane takes libm's values: the
/// reduction's products `y·PIO2_1`, `y·PIO2_2` are exact only up to 2^28 quarter turns and its
/// error grows with `y`, so no lane ever gets a value outside the tested bound.
pub(crate) const VECTOR_SIN_COS_MAX_RAD: f64 = 1024.0;

/// The most [`sin_cos_lanes`] differs from libm's `sin_cos` (glibc, correctly rounded in
/// practice) over |q| <= [`VECTOR_SIN_COS_MAX_RAD`]: [`SIN_COS_MAX_ULPS`] units in the last
/// place of libm's value, or [`SIN_COS_MAX_ABS_NEAR_ZERO`] absolute where the value is a sine
/// near a multiple of π or a cosine near an odd multiple of π/2. There the reduced angle is tiny
/// and its error absolute: the rounding of `q - y·PIO2_1 - y·PIO2_2` and of `y·PIO2_3` for the
/// quarter turns `|y| <= 652`, each at most half an ulp of `652 · 6.1e-17`, 3.2e-30, plus the three
/// parts' own error `652 · 1.5e-33`. Measured by `vector_sin_cos_is_libm_within_the_bound`
/// (4 million angles, 8 million values): 80.6 % libm's bits, 19.4 % 1 ulp off, 50 values 2 ulp
/// off, and 80 more than 2 ulp off, all near such zeros and at most 3.9e-30 off (libm's value
/// there is as small as 6e-19).
#[cfg(test)]
const SIN_COS_MAX_ULPS: u64 = 2;

/// See [`SIN_COS_MAX_ULPS`].
#[cfg(test)]
const SIN_COS_MAX_ABS_NEAR_ZERO: f64 = 1e-29;

/// π/2 in three parts (Cody and Waite's reduction; the split of Agner Fog's vector class library
/// and Cephes, whose `DP1`..`DP3` are π/4's): `PIO2_1` (exactly 1.570796310901641845703125) and
/// `PIO2_2` have 25 and 24 significant bits, so their products with a quarter-turn count below
/// 2^28 are exact, and `PIO2_1 + PIO2_2 + PIO2_3` is π/2 within 1.5e-33.
const PIO2_1: f64 = 1.5707963109016418;
const PIO2_2: f64 = 1.5893254712295857e-8;
const PIO2_3: f64 = 6.123233995736766e-17;

/// `1.5 · 2^52`: `x + ROUND_MAGIC - ROUND_MAGIC` is `x` rounded to the nearest integer (ties to
/// even) for |x| < 2^51, and the low bits of `x + ROUND_MAGIC`'s mantissa are that integer
/// (two's complement), which gives the quadrant without a conversion.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// Cephes' minimax polynomials on |r| <= π/4 (Moshier's `sin.c`, as in Agner Fog's vector class
/// library and `wide`): `sin r = r + r³ (S0 + S1 r² + ... + S5 r^10)`.
const SIN_POLY: [f64; 6] = [
    -0.1666666666666663,
    0.008333333333322118,
    -0.0001984126982958954,
    2.7557313621385722e-6,
    -2.5050747762857807e-8,
    1.5896230157654656e-10,
];

/// `cos r = 1 - r²/2 + r⁴ (C0 + C1 r² + ... + C5 r^10)`, same source.
const COS_POLY: [f64; 6] = [
    0.041666666666666595,
    -0.0013888888888873056,
    2.4801587288851704e-5,
    -2.755731417929674e-7,
    2.087570084197473e-9,
    -1.1358536521387682e-11,
];

/// `p[0] + p[1] x + ... + p[5] x^5` by Horner's rule.
#[inline(always)]
fn horner(p: &[f64; 6], x: Lane) -> Lane {
    let mut acc = Lane::splat(p[5]);
    for &c in p[..5].iter().rev() {
        acc = acc * x + Lane::splat(c);
    }
    acc
}

/// Sine and cosine of every lane's angle, computed on the lanes (plain arithmetic and bit
/// operations the compiler packs, no table, no branch): the angle less its nearest multiple `y`
/// of π/2 ([`PIO2_1`], [`ROUND_MAGIC`]), the polynomials [`SIN_POLY`] and [`COS_POLY`] of that
/// remainder, swapped and signed by `y mod 4`. Within [`SIN_COS_MAX_ULPS`] of libm's; libm's own
/// values for a lane beyond [`VECTOR_SIN_COS_MAX_RAD`] (or not finite). Measured (callgrind, the
/// 100 mm scan): about 13 instructions a lane against about 120 for libm's `sincos`. `wide`'s
/// `f64x8::sin_cos` (the same polynomials) was tried first: the compiler keeps it out of line,
/// compiled for SSE2 only, and the kernel around the call got slower than it saved.
#[inline(always)]
fn sin_cos_lanes(q: &LaneValues) -> (Lane, Lane) {
    let x = Lane(*q);
    let shifted = x * std::f64::consts::FRAC_2_PI + Lane::splat(ROUND_MAGIC);
    let y = shifted - Lane::splat(ROUND_MAGIC);
    let r = ((x - y * PIO2_1) - y * PIO2_2) - y * PIO2_3;
    let r2 = r * r;
    let sin_r = r + r * r2 * horner(&SIN_POLY, r2);
    let cos_r = (Lane::splat(1.0) - r2 * 0.5) + r2 * r2 * horner(&COS_POLY, r2);
    let (mut s, mut c) = (Lane::default(), Lane::default());
    for l in 0..LANES {
        let quadrant = shifted.0[l].to_bits();
        // All ones in odd quadrants: there the sine is cos r and the cosine sin r (signed below).
        let swap = 0u64.wrapping_sub(quadrant & 1);
        let (sin_bits, cos_bits) = (sin_r.0[l].to_bits(), cos_r.0[l].to_bits());
        let sin_sign = (quadrant & 2) << 62;
        let cos_sign = (quadrant.wrapping_add(1) & 2) << 62;
        s.0[l] = f64::from_bits(((cos_bits & swap) | (sin_bits & !swap)) ^ sin_sign);
        c.0[l] = f64::from_bits(((sin_bits & swap) | (cos_bits & !swap)) ^ cos_sign);
    }
    // `<=` is false at a NaN, so a NaN lane takes libm's NaN as well.
    let accurate = |q_l: f64| q_l.abs() <= VECTOR_SIN_COS_MAX_RAD;
    if !q.iter().fold(true, |all, q_l| all & accurate(*q_l)) {
        for (l, q_l) in q.iter().enumerate() {
            if !accurate(*q_l) {
                (s.0[l], c.0[l]) = q_l.sin_cos();
            }
        }
    }
    (s, c)
}

/// Sine and cosine of every lane's angle by libm, as [`crate::rnea`] takes them.
#[inline(always)]
fn sin_cos_libm(q: &LaneValues) -> (Lane, Lane) {
    let (mut s, mut c) = (Lane::default(), Lane::default());
    for (l, q_l) in q.iter().enumerate() {
        (s.0[l], c.0[l]) = q_l.sin_cos();
    }
    (s, c)
}

/// Angular velocity, angular acceleration and origin acceleration of a body, per lane.
type LaneMotion = (V3, V3, V3);

/// [`crate::rnea`]'s `forward_principal` on every lane.
#[inline(always)]
fn forward_principal<const A: usize>(
    (s, c): (Lane, Lane),
    p: &Vector3<f64>,
    (w0, dw0, a0): &LaneMotion,
    qd: Lane,
    qdd: Lane,
) -> LaneMotion {
    let (j, l) = ((A + 1) % 3, (A + 2) % 3);
    let a = rotate_back::<A>(
        s,
        c,
        &add3(&add3(a0, &cross_const(dw0, p)), &cross(w0, &cross_const(w0, p))),
    );
    let w_in = rotate_back::<A>(s, c, w0);
    let dw_in = rotate_back::<A>(s, c, dw0);
    let mut w = w_in;
    w[A] = w[A] + qd;
    let mut dw = dw_in;
    dw[A] = dw[A] + qdd;
    dw[j] = dw[j] + w_in[l] * qd;
    dw[l] = dw[l] - w_in[j] * qd;
    (w, dw, a)
}

/// Per-thread scratch of [`rnea_lanes`] (its own, beside [`crate::DynamicsData`]).
#[derive(Clone, Debug)]
pub struct LaneData {
    /// Sine and cosine of joint k's angle (index k-1), principal-axis joints.
    sin_cos: Vec<(Lane, Lane)>,
    /// Transform of body k in body k-1 (index k-1) per lane, general joints only.
    transform: Vec<[Pose; LANES]>,
    omega: Vec<V3>,
    domega: Vec<V3>,
    acc: Vec<V3>,
}

impl DynamicsModel {
    /// Scratch for [`rnea_lanes`] on this model.
    pub fn new_lane_data(&self) -> LaneData {
        let n = self.dof();
        LaneData {
            sin_cos: vec![(Lane::splat(0.0), Lane::splat(1.0)); n],
            transform: vec![[Pose::default(); LANES]; n],
            omega: vec![[Lane::default(); 3]; n + 1],
            domega: vec![[Lane::default(); 3]; n + 1],
            acc: vec![[Lane::default(); 3]; n + 1],
        }
    }

    /// `R v` for joint `k`'s (1-based) rotation at the lanes' state in `data`.
    #[inline(always)]
    fn lanes_to_parent(&self, data: &LaneData, k: usize, v: &V3) -> V3 {
        let (s, c) = data.sin_cos[k - 1];
        match self.frames[k - 1] {
            JointFrame::RevoluteX => rotate::<0>(s, c, v),
            JointFrame::RevoluteY => rotate::<1>(s, c, v),
            JointFrame::RevoluteZ => rotate::<2>(s, c, v),
            JointFrame::General => {
                let mut r = *v;
                for (l, x) in data.transform[k - 1].iter().enumerate() {
                    set_lane(&mut r, l, &(x.rotation * lane(v, l)));
                }
                r
            }
        }
    }

    /// `p × f` for joint `k`'s (1-based) origin `p` in body `k - 1`.
    #[inline(always)]
    fn lanes_origin_cross(&self, data: &LaneData, k: usize, f: &V3) -> V3 {
        match self.frames[k - 1] {
            JointFrame::General => {
                let mut r = *f;
                for (l, x) in data.transform[k - 1].iter().enumerate() {
                    set_lane(&mut r, l, &x.translation.cross(&lane(f, l)));
                }
                r
            }
            _ => const_cross(&self.chain.joints[k - 1].origin.translation, f),
        }
    }
}

/// Whether the CPU runs the AVX-512F builds of the lanes: AVX-512F and the features the
/// compiler may use with it (enabling `avx512f` enables AVX2, FMA and F16C too; a virtual CPU
/// can report AVX-512F with those masked).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx512f() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("fma")
        && std::is_x86_feature_detected!("f16c")
}

/// A computation on lane arrays for [`run_lane_kernel`], which compiles it once per instruction
/// set: `run` must be `#[inline(always)]`, so that each build below gets its own copy of it
/// (an out-of-line body would be compiled for the baseline instructions only).
pub(crate) trait LaneKernel {
    type Output;
    fn run(self) -> Self::Output;
}

/// Runs `kernel` compiled for AVX-512F or AVX where the CPU has them, else for the baseline
/// instructions. Every build rounds each operation as SSE2 does and fuses nothing (Rust never
/// contracts `a * b + c`), so all give the same bits; only the register width differs.
#[inline(always)]
pub(crate) fn run_lane_kernel<K: LaneKernel>(kernel: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    if has_avx512f() {
        // SAFETY: the CPU has AVX-512F and what enabling it implies, just checked.
        return unsafe { run_lane_kernel_avx512(kernel) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, just checked.
        return unsafe { run_lane_kernel_avx(kernel) };
    }
    kernel.run()
}

/// [`run_lane_kernel`]'s AVX build.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub(crate) unsafe fn run_lane_kernel_avx<K: LaneKernel>(kernel: K) -> K::Output {
    kernel.run()
}

/// [`run_lane_kernel`]'s AVX-512F build.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn run_lane_kernel_avx512<K: LaneKernel>(kernel: K) -> K::Output {
    kernel.run()
}

/// Joint torques of [`LANES`] states at once: `tau[i][l]` is [`crate::rnea`]'s torque of joint `i`
/// at the state `q[i][l]`, `qd[i][l]`, `qdd[i][l]` (joint `i`, lane `l`), up to the rounding of
/// the lanes' sines and cosines ([`sin_cos_lanes`]; see the module's note for the bound).
/// [`DynamicsError::Shape`] when a slice is not `model.dof()` long or `data` is another model's.
pub fn rnea_lanes(
    model: &DynamicsModel,
    data: &mut LaneData,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) -> Result<(), DynamicsError> {
    let n = model.dof();
    check_lengths(
        n,
        &[
            ("q", q.len()),
            ("qd", qd.len()),
            ("qdd", qdd.len()),
            ("tau", tau.len()),
            (
                "the lane scratch data (made by another model)",
                data.omega.len().saturating_sub(1),
            ),
        ],
    )?;
    #[cfg(target_arch = "x86_64")]
    if has_avx512f() {
        // SAFETY: the CPU has AVX-512F and what enabling it implies, just checked.
        unsafe { lanes_avx512(model, data, q, qd, qdd, tau) };
        return Ok(());
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, just checked.
        unsafe { lanes_avx(model, data, q, qd, qdd, tau) };
        return Ok(());
    }
    lanes_portable(model, data, q, qd, qdd, tau);
    Ok(())
}

/// [`lanes`] compiled for AVX: a lane array is two 256-bit registers and each lane operation two
/// instructions. AVX's packed arithmetic rounds as SSE2's does (IEEE 754, the same MXCSR), and
/// without the `fma` feature nothing can be fused, so the results are the portable path's bits.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn lanes_avx(
    model: &DynamicsModel,
    data: &mut LaneData,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) {
    lanes::<true>(model, data, q, qd, qdd, tau)
}

/// [`lanes`] compiled for AVX-512F: a lane array is one 512-bit register and each lane operation
/// one instruction; rounding as [`lanes_avx`]'s (IEEE 754, nothing fused), so the same bits.
/// Measured (perf, the 50 mm scan at one thread, the machine shared, two runs each): 8.5-8.9 % of
/// the run's time under AVX, 6.6-6.9 % under AVX-512.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn lanes_avx512(
    model: &DynamicsModel,
    data: &mut LaneData,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) {
    lanes::<true>(model, data, q, qd, qdd, tau)
}

/// [`lanes`] for the compilation target's baseline instructions (SSE2 on x86-64).
fn lanes_portable(
    model: &DynamicsModel,
    data: &mut LaneData,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) {
    lanes::<true>(model, data, q, qd, qdd, tau)
}

/// The forward and backward passes of [`rnea_lanes`], its slices checked; the joints' sines and
/// cosines from [`sin_cos_lanes`] (`VECTOR_SIN_COS`, the scan's path) or from libm lane by lane
/// (then every lane is [`crate::rnea`]'s result bit for bit: the tests check the rest of the
/// passes that way).
/// A six-joint chain whose joints are all about principal axes in the order of
/// [`ZYYXYX_AXES`] (the bundled robots') runs [`lanes_zyyxyx`], the rest [`lanes_general`]; both
/// give the same bits.
#[inline(always)]
fn lanes<const VECTOR_SIN_COS: bool>(
    model: &DynamicsModel,
    data: &mut LaneData,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) {
    if principal_axes_code(model) == Some(ZYYXYX_AXES) {
        lanes_zyyxyx::<VECTOR_SIN_COS>(model, q, qd, qdd, tau)
    } else {
        lanes_general::<VECTOR_SIN_COS>(model, data, q, qd, qdd, tau)
    }
}

/// Joints of the chains [`lanes_zyyxyx`] is unrolled for.
const SIX: usize = 6;

/// Principal axis index (0 x, 1 y, 2 z) of joint `k` (1-based) in an axes code of
/// [`principal_axes_code`].
const fn axis_of(code: u32, k: usize) -> usize {
    ((code >> (2 * (k - 1))) & 3) as usize
}

/// Axes code of [`principal_axes_code`] for joints about z, y, y, x, y, x (the bundled IRB 1600
/// and IRB 2400).
const ZYYXYX_AXES: u32 = 2 | (1 << 2) | (1 << 4) | (1 << 8);

/// The axes of a [`SIX`]-joint chain of principal-axis joints, two bits per joint (joint k at bits
/// `2(k-1)`, 0 x, 1 y, 2 z); `None` for another joint count or any general joint. Read from
/// `model.frames` at every call (a few compares beside the kernel's thousands of instructions),
/// so a model whose frames were changed after construction still takes the right kernel.
#[inline(always)]
fn principal_axes_code(model: &DynamicsModel) -> Option<u32> {
    if model.frames.len() != SIX {
        return None;
    }
    let mut code = 0;
    for (i, frame) in model.frames.iter().enumerate() {
        let axis = match frame {
            JointFrame::RevoluteX => 0,
            JointFrame::RevoluteY => 1,
            JointFrame::RevoluteZ => 2,
            JointFrame::General => return None,
        };
        code |= axis << (2 * i);
    }
    Some(code)
}

/// [`forward_principal`] for axis `axis` (a constant once inlined into [`lanes_zyyxyx`]).
#[inline(always)]
fn forward_on_axis(
    axis: usize,
    sc: (Lane, Lane),
    p: &Vector3<f64>,
    parent: &LaneMotion,
    qd: Lane,
    qdd: Lane,
) -> LaneMotion {
    match axis {
        0 => forward_principal::<0>(sc, p, parent, qd, qdd),
        1 => forward_principal::<1>(sc, p, parent, qd, qdd),
        _ => forward_principal::<2>(sc, p, parent, qd, qdd),
    }
}

/// [`rotate`] about axis `axis` (a constant once inlined into [`lanes_zyyxyx`]).
#[inline(always)]
fn rotate_on_axis(axis: usize, (s, c): (Lane, Lane), v: &V3) -> V3 {
    match axis {
        0 => rotate::<0>(s, c, v),
        1 => rotate::<1>(s, c, v),
        _ => rotate::<2>(s, c, v),
    }
}

/// Force and moment on body `k` (1-based) at its origin in its frame, from its motion
/// (`w`, `dw`, `a`) alone: [`lanes_general`]'s backward step before the child's wrench is added.
#[inline(always)]
fn body_wrench(b: &BodyDyn, (w, dw, a): &LaneMotion) -> (V3, V3) {
    let a_com = add3(&add3(a, &cross_const(dw, &b.com)), &cross(w, &cross_const(w, &b.com)));
    let f = [a_com[0] * b.mass, a_com[1] * b.mass, a_com[2] * b.mass];
    let nn = add3(
        &add3(&inertia_times(b, dw), &cross(w, &inertia_times(b, w))),
        &const_cross(&b.com, &f),
    );
    (f, nn)
}

/// [`lanes_general`] for a [`SIX`]-joint chain of principal-axis joints about the axes of
/// [`ZYYXYX_AXES`]: the same operations in the same order (so the same bits), with the joint
/// count and every joint's axis constants, so the passes unroll, the per-joint frame `match`
/// and the bounds checks vanish, and the sines, cosines and motions stay in local arrays instead
/// of [`LaneData`]. The slices must be [`SIX`] long (checked by [`rnea_lanes`]).
#[inline(always)]
fn lanes_zyyxyx<const VECTOR_SIN_COS: bool>(
    model: &DynamicsModel,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) {
    const AXES: u32 = ZYYXYX_AXES;
    let (q, qd, qdd): (&[LaneValues; SIX], &[LaneValues; SIX], &[LaneValues; SIX]) = (
        q.try_into().expect("six joints"),
        qd.try_into().expect("six joints"),
        qdd.try_into().expect("six joints"),
    );
    let tau: &mut [LaneValues; SIX] = tau.try_into().expect("six joints");
    let joints: &[_; SIX] = model.chain.joints[..SIX].try_into().expect("six joints");
    let bodies: &[BodyDyn; SIX] = model.bodies[..SIX].try_into().expect("six bodies");
    let g = -model.gravity_in_base;
    let mut sin_cos = [(Lane::default(), Lane::default()); SIX];
    let mut motion: [LaneMotion; SIX] = [([Lane::default(); 3], [Lane::default(); 3], [Lane::default(); 3]); SIX];
    let mut parent: LaneMotion = (
        [Lane::splat(0.0); 3],
        [Lane::splat(0.0); 3],
        [Lane::splat(g.x), Lane::splat(g.y), Lane::splat(g.z)],
    );
    // Written out joint by joint rather than looped: LLVM does not always unroll a loop body
    // this large, and the axes are constants only once it is.
    macro_rules! forward {
        ($k:literal) => {
            let sc = if VECTOR_SIN_COS {
                sin_cos_lanes(&q[$k - 1])
            } else {
                sin_cos_libm(&q[$k - 1])
            };
            sin_cos[$k - 1] = sc;
            let p = &joints[$k - 1].origin.translation;
            parent = forward_on_axis(
                axis_of(AXES, $k),
                sc,
                p,
                &parent,
                Lane(qd[$k - 1]),
                Lane(qdd[$k - 1]),
            );
            motion[$k - 1] = parent;
        };
    }
    forward!(1);
    forward!(2);
    forward!(3);
    forward!(4);
    forward!(5);
    forward!(6);
    // Backward pass, as in `lanes_general`.
    let (mut f_child, mut n_child) = body_wrench(&bodies[SIX - 1], &motion[SIX - 1]);
    tau[SIX - 1] = n_child[axis_of(AXES, SIX)].0;
    macro_rules! backward {
        ($k:literal) => {
            let (mut f, mut nn) = body_wrench(&bodies[$k - 1], &motion[$k - 1]);
            let (axis_c, sc_c) = (axis_of(AXES, $k + 1), sin_cos[$k]);
            let f_c = rotate_on_axis(axis_c, sc_c, &f_child);
            f = add3(&f, &f_c);
            nn = add3(
                &nn,
                &add3(
                    &rotate_on_axis(axis_c, sc_c, &n_child),
                    &const_cross(&joints[$k].origin.translation, &f_c),
                ),
            );
            tau[$k - 1] = nn[axis_of(AXES, $k)].0;
            f_child = f;
            n_child = nn;
        };
    }
    backward!(5);
    backward!(4);
    backward!(3);
    backward!(2);
    backward!(1);
    let _ = (f_child, n_child);
}

/// [`lanes`] for any chain: joint by joint, each joint's frame looked up at its step.
#[inline(always)]
fn lanes_general<const VECTOR_SIN_COS: bool>(
    model: &DynamicsModel,
    data: &mut LaneData,
    q: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau: &mut [LaneValues],
) {
    let n = model.dof();
    let g = -model.gravity_in_base;
    let mut parent: LaneMotion = (
        [Lane::splat(0.0); 3],
        [Lane::splat(0.0); 3],
        [Lane::splat(g.x), Lane::splat(g.y), Lane::splat(g.z)],
    );
    for k in 1..=n {
        let (qd_k, qdd_k) = (Lane(qd[k - 1]), Lane(qdd[k - 1]));
        let frame = model.frames[k - 1];
        let motion = if frame == JointFrame::General {
            let (kind, z) = (model.kinds[k - 1], &model.axes[k - 1]);
            let mut m = parent;
            for (l, &q_l) in q[k - 1].iter().enumerate() {
                let x = model.chain.joint_transform(k, q_l);
                let parent_l: Motion = (lane(&parent.0, l), lane(&parent.1, l), lane(&parent.2, l));
                let (w, dw, a) =
                    forward_general(&x.rotation, &x.translation, kind, z, &parent_l, qd_k.0[l], qdd_k.0[l]);
                set_lane(&mut m.0, l, &w);
                set_lane(&mut m.1, l, &dw);
                set_lane(&mut m.2, l, &a);
                data.transform[k - 1][l] = x;
            }
            m
        } else {
            let (s, c) = if VECTOR_SIN_COS {
                sin_cos_lanes(&q[k - 1])
            } else {
                sin_cos_libm(&q[k - 1])
            };
            data.sin_cos[k - 1] = (s, c);
            let p = &model.chain.joints[k - 1].origin.translation;
            match frame {
                JointFrame::RevoluteX => forward_principal::<0>((s, c), p, &parent, qd_k, qdd_k),
                JointFrame::RevoluteY => forward_principal::<1>((s, c), p, &parent, qd_k, qdd_k),
                _ => forward_principal::<2>((s, c), p, &parent, qd_k, qdd_k),
            }
        };
        data.omega[k] = motion.0;
        data.domega[k] = motion.1;
        data.acc[k] = motion.2;
        parent = motion;
    }
    // Backward pass, as in `rnea_with_gravity`.
    let mut f_child = [Lane::default(); 3];
    let mut n_child = [Lane::default(); 3];
    for k in (1..=n).rev() {
        let b = &model.bodies[k - 1];
        let (w, dw, a) = (&data.omega[k], &data.domega[k], &data.acc[k]);
        let a_com = add3(&add3(a, &cross_const(dw, &b.com)), &cross(w, &cross_const(w, &b.com)));
        let mut f = [a_com[0] * b.mass, a_com[1] * b.mass, a_com[2] * b.mass];
        let mut nn = add3(
            &add3(&inertia_times(b, dw), &cross(w, &inertia_times(b, w))),
            &const_cross(&b.com, &f),
        );
        if k < n {
            let f_c = model.lanes_to_parent(data, k + 1, &f_child);
            f = add3(&f, &f_c);
            nn = add3(
                &nn,
                &add3(
                    &model.lanes_to_parent(data, k + 1, &n_child),
                    &model.lanes_origin_cross(data, k + 1, &f_c),
                ),
            );
        }
        tau[k - 1] = match model.frames[k - 1] {
            JointFrame::RevoluteX => nn[0].0,
            JointFrame::RevoluteY => nn[1].0,
            JointFrame::RevoluteZ => nn[2].0,
            JointFrame::General => {
                let z = &model.axes[k - 1];
                std::array::from_fn(|l| match model.kinds[k - 1] {
                    JointKind::Revolute => lane(&nn, l).dot(z),
                    JointKind::Prismatic => lane(&f, l).dot(z),
                })
            }
        };
        f_child = f;
        n_child = nn;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rnea::{rnea, JointFrame};
    use ps_model::math::ulps;
    use ps_model::{load_urdf, Axis, Robot, Tool, UrdfOptions};
    use rand::{rngs::SmallRng, Rng, SeedableRng};
    use std::path::Path;

    fn bundled() -> Robot {
        let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf");
        load_urdf(&urdf, &UrdfOptions::default()).unwrap()
    }

    /// A joint with a rotated origin, one about a general axis, a prismatic one along a principal
    /// axis and one along a general axis, beside principal revolute joints.
    fn mixed() -> Robot {
        let mut robot = bundled();
        let tilted = *nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.1).matrix();
        robot.joints[1].origin_in_parent.rotation = tilted;
        robot.joints[2].axis = Axis::from_unit(Vector3::new(0.0, -1.0, 0.0));
        robot.joints[3].kind = JointKind::Prismatic;
        robot.joints[5].kind = JointKind::Prismatic;
        robot.joints[5].axis = Axis::from_unit(Vector3::new(1.0, 2.0, 2.0) / 3.0);
        robot
    }

    /// The most a torque of [`rnea_lanes`] (the vectorised sines and cosines) differs from
    /// [`rnea`]'s, relative to the largest torque magnitude of its sample plus 1 N·m (a torque
    /// near zero is a sum of larger terms, whose rounding sets its error). Measured over the
    /// random states of [`assert_lanes_match_rnea`] on every test model: at most 1.8e-15.
    const LANES_TORQUE_MAX_REL: f64 = 1e-14;

    /// Every lane of [`rnea_lanes`] against [`rnea`] at random states (some at rest, some with
    /// zero joint values, where signed zeros could differ): the lanes with libm's sines and
    /// cosines bit for bit, the scan's (the vectorised ones) within [`LANES_TORQUE_MAX_REL`];
    /// the AVX and the baseline-instruction code give the same bits.
    fn assert_lanes_match_rnea(model: &DynamicsModel) {
        let n = model.dof();
        let (mut data, mut lanes) = (model.new_data(), model.new_lane_data());
        let mut rng = SmallRng::seed_from_u64(41);
        let mut worst: f64 = 0.0;
        for round in 0..300 {
            let mut state = vec![[0.0; LANES]; 3 * n];
            for (i, v) in state.iter_mut().enumerate() {
                for x in v.iter_mut() {
                    // Rounds 0 mod 5 at rest (gravity only), 1 mod 5 with a third of the values zero.
                    let at_rest = round % 5 == 0 && i >= n;
                    let zero = round % 5 == 1 && rng.random_range(0..3) == 0;
                    *x = if at_rest || zero {
                        0.0
                    } else {
                        rng.random_range(-3.0..3.0)
                    };
                }
            }
            let (q, rest) = state.split_at(n);
            let (qd, qdd) = rest.split_at(n);
            let mut tau = vec![[0.0; LANES]; n];
            rnea_lanes(model, &mut lanes, q, qd, qdd, &mut tau).unwrap();
            // The baseline-instruction code too (`rnea_lanes` takes the AVX one where the CPU has it).
            let mut tau_portable = vec![[0.0; LANES]; n];
            lanes_portable(model, &mut lanes, q, qd, qdd, &mut tau_portable);
            let lane_bits = |v: &[LaneValues]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<u64>>();
            assert_eq!(
                lane_bits(&tau),
                lane_bits(&tau_portable),
                "at q {q:?} qd {qd:?} qdd {qdd:?}"
            );
            // The AVX code too where the dispatch took AVX-512.
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx") {
                let mut tau_avx = vec![[0.0; LANES]; n];
                // SAFETY: the CPU has AVX, just checked.
                unsafe { lanes_avx(model, &mut lanes, q, qd, qdd, &mut tau_avx) };
                assert_eq!(lane_bits(&tau_avx), lane_bits(&tau_portable), "AVX at q {q:?}");
            }
            let mut tau_libm = vec![[0.0; LANES]; n];
            super::lanes::<false>(model, &mut lanes, q, qd, qdd, &mut tau_libm);
            for l in 0..LANES {
                let pick = |v: &[LaneValues]| v.iter().map(|x| x[l]).collect::<Vec<f64>>();
                let (ql, qdl, qddl) = (pick(q), pick(qd), pick(qdd));
                let mut expected = vec![0.0; n];
                rnea(model, &mut data, &ql, &qdl, &qddl, &mut expected).unwrap();
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
                assert_eq!(
                    bits(&pick(&tau_libm)),
                    bits(&expected),
                    "lane {l} at q {ql:?} qd {qdl:?} qdd {qddl:?}"
                );
                let scale = 1.0 + expected.iter().fold(0.0f64, |m, t| m.max(t.abs()));
                for (got, want) in pick(&tau).iter().zip(&expected) {
                    worst = worst.max((got - want).abs() / scale);
                }
            }
        }
        eprintln!("vectorised sin/cos: torques within {worst:.2e} of the scalar RNEA's (relative)");
        assert!(worst <= LANES_TORQUE_MAX_REL, "{worst:e}");
    }

    /// [`sin_cos_lanes`] against libm's `sin_cos` in every lane: within [`SIN_COS_MAX_ULPS`] (or
    /// [`SIN_COS_MAX_ABS_NEAR_ZERO`]) uniformly over |q| <= 4π (the joints' range) and over the whole accurate range, at
    /// log-uniform magnitudes down to 1e-300, and at every multiple of π/4 up to the limit and
    /// its neighbours (where the quadrant changes and the sine or the cosine is near zero);
    /// beyond the limit, at infinities and at NaN, libm's own values.
    #[test]
    fn vector_sin_cos_is_libm_within_the_bound() {
        use std::f64::consts::{FRAC_PI_4, PI};
        const LIMIT: f64 = VECTOR_SIN_COS_MAX_RAD;
        let mut rng = SmallRng::seed_from_u64(23);
        let mut angles: Vec<f64> = (0..2_000_000).map(|_| rng.random_range(-4.0 * PI..4.0 * PI)).collect();
        angles.extend((0..1_000_000).map(|_| rng.random_range(-LIMIT..=LIMIT)));
        angles.extend((0..1_000_000).map(|_| {
            let magnitude = 10f64.powf(rng.random_range(-300.0..LIMIT.log10()));
            if rng.random_bool(0.5) {
                magnitude
            } else {
                -magnitude
            }
        }));
        let quarter_turns = (LIMIT / FRAC_PI_4) as u64;
        for k in 1..=quarter_turns {
            let bits = (k as f64 * FRAC_PI_4).to_bits();
            for b in bits - 3..=bits + 3 {
                angles.extend([f64::from_bits(b), -f64::from_bits(b)]);
            }
        }
        angles.extend([0.0, -0.0, 5e-324, -5e-324, 1e-300, LIMIT, -LIMIT]);
        // How many values are 0, 1, 2 or more ulp off; the worst absolute error of those more than
        // SIN_COS_MAX_ULPS off, and the first value outside both bounds.
        let (mut by_ulps, mut worst_abs_beyond_ulps, mut outside) = ([0usize; 4], 0.0f64, None);
        for chunk in angles.chunks(LANES) {
            let mut q = [0.25; LANES];
            q[..chunk.len()].copy_from_slice(chunk);
            let (s, c) = sin_cos_lanes(&q);
            for (l, q_l) in q.iter().enumerate() {
                let (want_s, want_c) = q_l.sin_cos();
                for (got, want) in [(s.0[l], want_s), (c.0[l], want_c)] {
                    let (d, e) = (ulps(got, want), (got - want).abs());
                    by_ulps[(d as usize).min(3)] += 1;
                    if d > SIN_COS_MAX_ULPS {
                        worst_abs_beyond_ulps = worst_abs_beyond_ulps.max(e);
                        // Written so that a NaN is outside.
                        let near_zero_bound_holds = e <= SIN_COS_MAX_ABS_NEAR_ZERO;
                        if !near_zero_bound_holds && outside.is_none() {
                            outside = Some((*q_l, got, want));
                        }
                    }
                }
            }
        }
        eprintln!(
            "sin_cos_lanes: {} angles, values 0/1/2/more ulp off {by_ulps:?}, those more than {SIN_COS_MAX_ULPS} ulp off at most {worst_abs_beyond_ulps:.2e}",
            angles.len()
        );
        assert_eq!(outside, None, "(angle, sin_cos_lanes, libm)");
        // Outside the accurate range, in any lane beside accurate ones: libm's bits (NaN for a NaN
        // and for an infinity).
        let just_beyond = f64::from_bits(LIMIT.to_bits() + 1);
        for x in [just_beyond, 1025.0, 3e8, 1e22, f64::MAX, f64::INFINITY, f64::NAN] {
            for x in [x, -x] {
                for l in 0..LANES {
                    let mut q = [0.5; LANES];
                    q[l] = x;
                    let (s, c) = sin_cos_lanes(&q);
                    let (want_s, want_c) = x.sin_cos();
                    for (got, want) in [(s.0[l], want_s), (c.0[l], want_c)] {
                        assert!(
                            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                            "{x:e}"
                        );
                    }
                    let (s_half, c_half) = 0.5f64.sin_cos();
                    assert!(ulps(s.0[(l + 1) % LANES], s_half) <= SIN_COS_MAX_ULPS, "{x:e}");
                    assert!(ulps(c.0[(l + 1) % LANES], c_half) <= SIN_COS_MAX_ULPS, "{x:e}");
                }
            }
        }
    }

    #[test]
    fn every_lane_agrees_with_the_scalar_rnea_on_the_bundled_robot() {
        let model = DynamicsModel::new(&bundled(), Some(&Tool::bundled_default()));
        assert!(model.frames.iter().all(|f| *f != JointFrame::General));
        assert_lanes_match_rnea(&model);
        // Under another gravity (an inclined or inverted mount).
        let mut tilted = model.clone();
        tilted.gravity_in_base = Vector3::new(1.5, -2.0, 9.5);
        assert_lanes_match_rnea(&tilted);
    }

    #[test]
    fn every_lane_agrees_with_the_scalar_rnea_with_general_joints_and_inertias() {
        let model = DynamicsModel::new(&mixed(), Some(&Tool::bundled_default()));
        let general: Vec<bool> = model.frames.iter().map(|f| *f == JointFrame::General).collect();
        assert_eq!(general, [false, true, true, true, false, true]);
        assert_lanes_match_rnea(&model);
        // Every joint and body on the general path (full inertia products).
        let mut all_general = DynamicsModel::new(&bundled(), Some(&Tool::bundled_default()));
        all_general.frames.iter_mut().for_each(|f| *f = JointFrame::General);
        all_general.bodies.iter_mut().for_each(|b| b.diagonal = false);
        assert_lanes_match_rnea(&all_general);
        // Full inertia products on the principal-axis joints.
        let mut full_inertia = DynamicsModel::new(&bundled(), Some(&Tool::bundled_default()));
        full_inertia.bodies.iter_mut().for_each(|b| {
            b.inertia_com[(0, 1)] = 0.01;
            b.inertia_com[(1, 0)] = 0.01;
            b.diagonal = false;
        });
        assert_lanes_match_rnea(&full_inertia);
    }

    /// Random lane states of `n` joints (q, qd, qdd one after another): values in ±3, about a
    /// third of them +0 or -0 (signed zeros reach the torques' signs), some rounds at rest.
    fn random_states(rng: &mut SmallRng, n: usize, round: usize) -> Vec<LaneValues> {
        let mut state = vec![[0.0; LANES]; 3 * n];
        for (i, v) in state.iter_mut().enumerate() {
            for x in v.iter_mut() {
                *x = match rng.random_range(0..6) {
                    _ if round.is_multiple_of(4) && i >= n => 0.0,
                    0 => 0.0,
                    1 => -0.0,
                    _ => rng.random_range(-3.0..3.0),
                };
            }
        }
        state
    }

    /// [`lanes_zyyxyx`] against [`lanes_general`] bit for bit (both sine and cosine paths, the
    /// AVX and baseline builds through the dispatch), where the unrolled kernel applies; where it
    /// does not (general joints, other axes), the dispatch takes the general kernel.
    fn assert_unrolled_is_general(model: &DynamicsModel) {
        let n = model.dof();
        let unrolled = principal_axes_code(model) == Some(ZYYXYX_AXES);
        let mut lanes = model.new_lane_data();
        let mut rng = SmallRng::seed_from_u64(7);
        let bits = |v: &[LaneValues]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<u64>>();
        for round in 0..400 {
            let state = random_states(&mut rng, n, round);
            let (q, rest) = state.split_at(n);
            let (qd, qdd) = rest.split_at(n);
            let (mut want, mut want_libm) = (vec![[0.0; LANES]; n], vec![[0.0; LANES]; n]);
            lanes_general::<true>(model, &mut lanes, q, qd, qdd, &mut want);
            lanes_general::<false>(model, &mut lanes, q, qd, qdd, &mut want_libm);
            let mut got = vec![[0.0; LANES]; n];
            rnea_lanes(model, &mut lanes, q, qd, qdd, &mut got).unwrap();
            assert_eq!(bits(&got), bits(&want), "dispatch at q {q:?} qd {qd:?} qdd {qdd:?}");
            let mut got_portable = vec![[0.0; LANES]; n];
            lanes_portable(model, &mut lanes, q, qd, qdd, &mut got_portable);
            assert_eq!(bits(&got_portable), bits(&want), "portable at q {q:?}");
            if unrolled {
                let (mut got, mut got_libm) = (vec![[0.0; LANES]; n], vec![[0.0; LANES]; n]);
                lanes_zyyxyx::<true>(model, q, qd, qdd, &mut got);
                lanes_zyyxyx::<false>(model, q, qd, qdd, &mut got_libm);
                assert_eq!(bits(&got), bits(&want), "at q {q:?} qd {qd:?} qdd {qdd:?}");
                assert_eq!(bits(&got_libm), bits(&want_libm), "libm at q {q:?}");
            }
        }
    }

    #[test]
    fn the_unrolled_six_joint_kernel_gives_the_general_kernels_bits() {
        let model = DynamicsModel::new(&bundled(), Some(&Tool::bundled_default()));
        assert_eq!(principal_axes_code(&model), Some(ZYYXYX_AXES));
        assert_unrolled_is_general(&model);
        let mut tilted = model.clone();
        tilted.gravity_in_base = Vector3::new(1.5, -2.0, 9.5);
        assert_unrolled_is_general(&tilted);
        let mut full_inertia = model.clone();
        full_inertia.bodies.iter_mut().for_each(|b| {
            b.inertia_com[(0, 1)] = 0.01;
            b.inertia_com[(1, 0)] = 0.01;
            b.diagonal = false;
        });
        assert_unrolled_is_general(&full_inertia);
        let irb2400 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb2400/irb2400.urdf");
        let irb2400 = DynamicsModel::new(&load_urdf(&irb2400, &UrdfOptions::default()).unwrap(), None);
        assert_eq!(principal_axes_code(&irb2400), Some(ZYYXYX_AXES));
        assert_unrolled_is_general(&irb2400);
        // Not unrolled: general joints, and principal joints in another order.
        let mixed = DynamicsModel::new(&mixed(), Some(&Tool::bundled_default()));
        assert_eq!(principal_axes_code(&mixed), None);
        assert_unrolled_is_general(&mixed);
        let mut other_axes = bundled();
        other_axes.joints[3].axis = Axis::from_unit(Vector3::new(0.0, 0.0, 1.0));
        let other_axes = DynamicsModel::new(&other_axes, None);
        assert!(principal_axes_code(&other_axes).is_some_and(|c| c != ZYYXYX_AXES));
        assert_unrolled_is_general(&other_axes);
    }

    #[test]
    fn slices_of_the_wrong_length_are_a_shape_error() {
        let model = DynamicsModel::new(&bundled(), None);
        let mut lanes = model.new_lane_data();
        let (state, short) = (vec![[0.0; LANES]; 6], vec![[0.0; LANES]; 5]);
        let mut tau = vec![[0.0; LANES]; 6];
        let e = rnea_lanes(&model, &mut lanes, &state, &short, &state, &mut tau).unwrap_err();
        assert_eq!(e.to_string(), "qd has 5 values, the model 6 joints");
        let other = DynamicsModel::new(&mixed(), None);
        let mut foreign = other.new_lane_data();
        foreign.omega.pop();
        let e = rnea_lanes(&other, &mut foreign, &state, &state, &state, &mut tau).unwrap_err();
        assert!(e.to_string().contains("made by another model"), "{e}");
    }
}
