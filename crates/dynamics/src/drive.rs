//! Drive and power model: joint torque and motion to motor torque, current and electrical power.
//!
//! Per axis, with gear ratio `r`, efficiency `η`, rotor inertia `J`, Coulomb friction `Fc`, viscous
//! friction `b` (all motor side), torque constant `Kt` (per A RMS phase current), phase resistance
//! `R` (phase to neutral) and a constant drive loss `P0`:
//!
//! - motor speed `ω = r qd`;
//! - load torque at the motor `τ_load = τ/r · (w/η + (1-w)·η)`, where `w = ½(1 + sgn(τ)·tanh(ω/ωs))`
//!   is 1 when the motor drives the load (power flows to the arm, gear losses on top) and 0 when the
//!   load drives the motor (braking, the gear eats part of the returned power); blending through
//!   `tanh` keeps the torque continuous when the speed crosses zero;
//! - friction on the motor side of the gear `τ_f = Fc·tanh(ω/ωs) + b·ω` (continuous through 0),
//!   with Stribeck data `(Fc + (Fs - Fc)·exp(-(ω/ωst)²))·tanh(ω/ωs) + b·ω`;
//! - `τ_motor = τ_load + J r qdd + τ_f`;
//! - current `I = τ_motor / Kt` (RMS), copper loss `3 R I²` (three phases);
//! - electrical axis power `p = τ_motor ω + 3 R I² + P0` (negative when the axis regenerates).
//!
//! The total at each instant follows the regeneration policy ([`Regen`]). Without drive data the
//! model is the rigid-body mechanical power `τ qd` per axis, and says so.

use crate::lanes::{LaneValues, LANES};
use ps_model::Drives;

/// What happens to power that braking axes return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Regen {
    /// Axes share a DC bus: braking axes feed driving axes at the same instant; net negative bus
    /// power is burnt in the brake resistor and counts as zero.
    DcBus,
    /// No exchange: each axis's negative power is clipped to zero.
    None,
    /// Net negative bus power is returned to the grid and counts negative.
    Full,
    /// Braking energy charges the drives' DC-link capacitor (up to its capacity, the rest is burnt
    /// in the brake resistor) and is used again before the supply is drawn on. The energy is that
    /// of the cyclic steady state: the robot repeats the cycle, so the link holds at the start of
    /// a cycle what it held at the end of the previous one ([`DcLinkCycle`]).
    DcLink,
}

impl std::str::FromStr for Regen {
    type Err = String;
    fn from_str(s: &str) -> Result<Regen, String> {
        match s {
            "dc-bus" => Ok(Regen::DcBus),
            "none" => Ok(Regen::None),
            "full" => Ok(Regen::Full),
            "dc-link" => Ok(Regen::DcLink),
            _ => Err(format!(
                "unknown regeneration policy '{s}': use dc-bus, none, full or dc-link"
            )),
        }
    }
}

impl std::fmt::Display for Regen {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Regen::DcBus => "dc-bus",
            Regen::None => "none",
            Regen::Full => "full",
            Regen::DcLink => "dc-link",
        })
    }
}

/// A joint-to-motor coupling: motor angles `C q` (before the gear), motor-side torques `C^-T τ`.
#[derive(Clone, Debug)]
struct Coupling {
    c: Vec<Vec<f64>>,
    inv_t: Vec<Vec<f64>>,
}

impl Coupling {
    fn from_drives(d: &Drives) -> Option<Coupling> {
        Some(Coupling {
            c: d.coupling.clone()?,
            inv_t: d.coupling_inverse_transpose()?,
        })
    }

    /// Torque, speed and acceleration that motor `i` sees (joint units, before the gear).
    #[inline]
    fn motor_side(&self, i: usize, tau: &[f64], qd: &[f64], qdd: &[f64]) -> (f64, f64, f64) {
        let dot = |row: &[f64], v: &[f64]| row.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
        (dot(&self.inv_t[i], tau), dot(&self.c[i], qd), dot(&self.c[i], qdd))
    }
}

/// The Stribeck parameters of an axis that has them: (Fs - Fc, 1 / ωst).
fn stribeck_params(a: &ps_model::AxisDrive) -> Option<(f64, f64)> {
    match (a.static_friction_nm, a.stribeck_speed_rad_s) {
        (Some(fs), Some(speed)) => Some((fs - a.coulomb_friction_nm, 1.0 / speed)),
        _ => None,
    }
}

/// Motor-side friction at motor speed `w` (rad/s), with `sgn_w = tanh(w / ωs)` the smoothed sign:
/// `(Fc + (Fs - Fc) exp(-(w/ωst)²)) sgn_w + b w`, Coulomb + viscous without Stribeck data. Smooth
/// through zero speed (the level is even in `w`, the smoothed sign odd and continuous).
#[inline]
fn friction_torque(a: &AxisParams, w: f64, sgn_w: f64) -> f64 {
    let level = match a.stribeck {
        None => a.coulomb,
        Some((excess, inv_speed)) => {
            let x = w * inv_speed;
            a.coulomb + excess * (-x * x).exp()
        }
    };
    level * sgn_w + a.viscous * w
}

/// From this |x| on, `tanh(x)` is ±1 in f64: `1 - tanh(22) ≈ 1.6e-19` is far below half the
/// spacing of doubles below 1 (`2^-54 ≈ 5.6e-17`), so ±1 is the correctly rounded value, and
/// glibc's `tanh` returns exactly that from 22 on (its own cut-off) without computing.
const TANH_SATURATION: f64 = 22.0;

/// `tanh(x)`, the friction's smoothed sign, without the libm call where it saturates (most samples:
/// a moving axis's motor speed is far beyond the smoothing width). The same value as `x.tanh()`.
#[inline]
fn smoothed_sign(x: f64) -> f64 {
    if x.abs() >= TANH_SATURATION {
        1.0f64.copysign(x)
    } else {
        x.tanh()
    }
}

/// [`smoothed_sign`] of every lane: ±1 by the sign alone where all lanes saturate (a moving
/// axis), else [`tanh_lanes`] (`wide`'s `f64x8::tanh`: Agner Fog's vector class library,
/// `-t / (t + 2)` with `t = expm1(-2|x|)`, ±1 from |x| > 19.062, `x` itself below 5e-8), within
/// [`SMOOTHED_SIGN_MAX_ULPS`] of libm's `tanh` (its ±1, NaN at NaN). Measured (callgrind, the
/// 100 mm scan, where 36 % of the axis samples are below saturation, 745,158 libm `tanh` calls
/// before): `axis_power_lanes` 166 -> 148 M instructions, 488 -> 433 per sample.
#[inline(always)]
fn smoothed_sign_lanes(x: &LaneValues) -> LaneValues {
    let saturated = x.iter().fold(true, |all, x| all & (x.abs() >= TANH_SATURATION));
    if saturated {
        let mut one = [1.0f64; LANES];
        one.iter_mut().zip(x).for_each(|(o, x)| *o = o.copysign(*x));
        one
    } else {
        tanh_lanes(x)
    }
}

/// From this |x| on `wide`'s `tanh` is ±1 (its cut-off: `e^-2x < 2^-54`).
const WIDE_TANH_ONE_ABOVE: f64 = 19.062;
/// Below this |x| `wide`'s `tanh` is x.
const WIDE_TANH_IDENTITY_BELOW: f64 = 5e-8;
/// Below this argument `wide`'s `exp_m1` is -1 (`e^x < 2^-54`); where every lane is, it returns
/// -1 for all without computing.
const WIDE_EXPM1_MINUS_ONE_BELOW: f64 = -37.429;
/// `ln 2` in two parts for the reduction `x - r ln 2` (fdlibm's split, as `wide` takes it).
const LN2_HI: f64 = 0.693145751953125;
const LN2_LO: f64 = 1.428_606_820_309_417_2e-6;
/// `x + ROUND_MAGIC - ROUND_MAGIC` is `x` rounded to the nearest integer, ties to even, for
/// |x| < 2^51 (here |x| <= 56): the value `wide`'s `round_ties_even` gives.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// `2^52 + 1023`: `(r + POW2_BIAS)`'s bits shifted left by 52 are `2^r` for integral
/// `r` in [-1022, 1023] (`wide`'s `vm_pow2n`).
const POW2_BIAS: f64 = 4_503_599_627_370_496.0 + 1023.0;
/// `1 / k!` for k = 2..13, the Taylor coefficients of `wide`'s `exp_m1`.
const EXPM1_POLY: [f64; 12] = [
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362880.0,
    1.0 / 3628800.0,
    1.0 / 39916800.0,
    1.0 / 479001600.0,
    1.0 / 6227020800.0,
];

/// `wide` 1.7's `f64x8::tanh`, the same operations in the same order on plain lane arrays, so
/// that it is inlined into (and compiled for) the AVX-512 and AVX builds of the drive loop: `wide`
/// picks its instructions when it is compiled (SSE2 on the default target), and its `tanh` ran
/// out of line in 128-bit halves (callgrind, the 100 mm scan: 72 M instructions). Every product
/// and sum rounds on its own (`wide`'s `mul_add` is a product then a sum without the `fma`
/// feature), so these are `wide`'s bits on the default target (tested) and the same bits on
/// every target (Rust never fuses), within [`SMOOTHED_SIGN_MAX_ULPS`] of libm's `tanh`. Lanes
/// where |x| > [`WIDE_TANH_ONE_ABOVE`] (±1), below [`WIDE_TANH_IDENTITY_BELOW`] (x) or NaN (NaN)
/// take those values, as in `wide`, whatever their arithmetic gave.
#[inline(always)]
fn tanh_lanes(x: &LaneValues) -> LaneValues {
    let mut one = [1.0f64; LANES];
    one.iter_mut().zip(x).for_each(|(o, x)| *o = o.copysign(*x));
    if x.iter().fold(true, |all, x| all & (x.abs() > WIDE_TANH_ONE_ABOVE)) {
        return one;
    }
    // exp_m1(-2|x|).
    let mut y = [0.0; LANES];
    y.iter_mut().zip(x).for_each(|(y, x)| *y = -2.0 * x.abs());
    let mut t = [-1.0; LANES];
    if !y.iter().fold(true, |all, y| all & (*y < WIDE_EXPM1_MINUS_ONE_BELOW)) {
        // One step at a time over all lanes (each step a packed instruction per register): one
        // loop over the lanes doing every step was compiled lane by lane, in scalar
        // instructions. Measured (callgrind, the 100 mm scan), with the masks of
        // [`select_lanes`]: `axes_power_lanes_avx` 83 -> 47 M instructions.
        let mut r = [0.0; LANES];
        for (r, y) in r.iter_mut().zip(&y) {
            *r = (*y * std::f64::consts::LOG2_E + ROUND_MAGIC) - ROUND_MAGIC;
        }
        let mut v = [0.0; LANES];
        for ((v, y), r) in v.iter_mut().zip(&y).zip(&r) {
            *v = (*y - r * LN2_HI) - r * LN2_LO;
        }
        let z = expm1_polynomial_lanes(&v);
        for ((t, r), z) in t.iter_mut().zip(&r).zip(&z) {
            // 2^r; `wide` multiplies by a scale 2^0 = 1 too (exact), which matters only where
            // r > 1023, never here (y <= 0).
            let pow2_r = f64::from_bits((r + POW2_BIAS).to_bits() << 52);
            let e = (z + 1.0) * pow2_r;
            // `if r == 0 { z } else { e - 1 }` as a bit mask: the compiler made the `if` a
            // branch, and then the whole loop lane by lane.
            *t = select_lanes(*r == 0.0, *z, e - 1.0);
        }
    }
    let mut out = [0.0; LANES];
    for (((o, x), t), one) in out.iter_mut().zip(x).zip(&t).zip(&one) {
        let sign = x.to_bits() & (1 << 63);
        let exp_based = f64::from_bits((-t / (t + 2.0)).to_bits() ^ sign);
        let a = x.abs();
        // NaN compares false both ways: the arithmetic's NaN. (`if a > ONE_ABOVE { one } else if
        // a < IDENTITY_BELOW { x } else { exp_based }`, as masks for the reason above.)
        *o = select_lanes(
            a > WIDE_TANH_ONE_ABOVE,
            *one,
            select_lanes(a < WIDE_TANH_IDENTITY_BELOW, *x, exp_based),
        );
    }
    out
}

/// `wide`'s `polynomial_13!` of [`EXPM1_POLY`] (Estrin's scheme, x as the linear term, no
/// constant), each `mul_add` a product then a sum: the reference of [`expm1_polynomial_lanes`].
#[cfg(test)]
fn expm1_polynomial(x: f64) -> f64 {
    let c = &EXPM1_POLY;
    let x2 = x * x;
    let x4 = x2 * x2;
    let x8 = x4 * x4;
    let high = x4 * (x * c[11] + c[10]) + (x2 * (x * c[9] + c[8]) + (x * c[7] + c[6]));
    let low = x4 * (x2 * (x * c[5] + c[4]) + (x * c[3] + c[2])) + (x2 * (x * c[1] + c[0]) + x);
    x8 * high + low
}

/// `if condition { a } else { b }` by bit masks rather than a branch, so that a loop over the
/// lanes that uses it stays packed (the same value as the `if`).
#[inline(always)]
fn select_lanes(condition: bool, a: f64, b: f64) -> f64 {
    let mask = 0u64.wrapping_sub(u64::from(condition));
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// `a · b + c` of every lane (the product rounded, then the sum: `wide`'s `mul_add` without the
/// `fma` feature).
#[inline(always)]
fn mul_add_lanes(a: &LaneValues, b: &LaneValues, c: &LaneValues) -> LaneValues {
    let mut r = [0.0; LANES];
    for (((r, a), b), c) in r.iter_mut().zip(a).zip(b).zip(c) {
        *r = a * b + c;
    }
    r
}

/// `x · c1 + c0` of every lane, for constants `c1`, `c0`.
#[inline(always)]
fn affine_lanes(x: &LaneValues, c1: f64, c0: f64) -> LaneValues {
    let mut r = [0.0; LANES];
    for (r, x) in r.iter_mut().zip(x) {
        *r = x * c1 + c0;
    }
    r
}

/// `a · b` of every lane.
#[inline(always)]
fn mul_lanes(a: &LaneValues, b: &LaneValues) -> LaneValues {
    let mut r = [0.0; LANES];
    for ((r, a), b) in r.iter_mut().zip(a).zip(b) {
        *r = a * b;
    }
    r
}

/// [`expm1_polynomial`] of every lane, each of its operations over all lanes before the next
/// (the same operations in the same order per lane: its bits, tested).
#[inline(always)]
fn expm1_polynomial_lanes(x: &LaneValues) -> LaneValues {
    let c = &EXPM1_POLY;
    let x2 = mul_lanes(x, x);
    let x4 = mul_lanes(&x2, &x2);
    let x8 = mul_lanes(&x4, &x4);
    let high = mul_add_lanes(
        &x4,
        &affine_lanes(x, c[11], c[10]),
        &mul_add_lanes(&x2, &affine_lanes(x, c[9], c[8]), &affine_lanes(x, c[7], c[6])),
    );
    let low = mul_add_lanes(
        &x4,
        &mul_add_lanes(&x2, &affine_lanes(x, c[5], c[4]), &affine_lanes(x, c[3], c[2])),
        &mul_add_lanes(&x2, &affine_lanes(x, c[1], c[0]), x),
    );
    mul_add_lanes(&x8, &high, &low)
}

/// The most [`smoothed_sign_lanes`] differs from libm's `tanh`, in units in the last place of
/// libm's value: 8 where |x| < [`WIDE_TANH_IDENTITY_BELOW`] (`wide` returns x there, off by
/// x³/3, x²/3 <= 8.3e-16 relative), [`SMOOTHED_SIGN_MAX_ULPS_ABOVE`] elsewhere. Measured by
/// `the_smoothed_sign_of_the_lanes_is_tanh_within_the_bound` (3 million arguments): 68.8 %
/// libm's bits, 25.3 % 1 ulp off, 5.8 % 2 ulp, 1,469 values 3 to 7 ulp; 7 ulp at most below
/// 5e-8, 4 from there on.
#[cfg(test)]
const SMOOTHED_SIGN_MAX_ULPS: u64 = 8;

/// See [`SMOOTHED_SIGN_MAX_ULPS`].
#[cfg(test)]
const SMOOTHED_SIGN_MAX_ULPS_ABOVE: u64 = 4;

/// [`PowerModel::axis_power_lanes`]' loop over the axes (one drive per joint, lengths checked),
/// compiled for AVX: the lanes' arithmetic in 256-bit registers, each operation rounding as SSE2's
/// does and nothing fused (no `fma` feature), so the portable loop's bits (as for AVX-512F).
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn axes_power_lanes_avx(
    axes: &[AxisParams],
    smoothing_rad_s: f64,
    tau: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau_motor: &mut [LaneValues],
    p_axis: &mut [LaneValues],
) {
    axes_power_lanes(axes, smoothing_rad_s, tau, qd, qdd, tau_motor, p_axis)
}

/// [`axes_power_lanes_avx`] for AVX-512F: a lane array is one 512-bit register.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn axes_power_lanes_avx512(
    axes: &[AxisParams],
    smoothing_rad_s: f64,
    tau: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau_motor: &mut [LaneValues],
    p_axis: &mut [LaneValues],
) {
    axes_power_lanes(axes, smoothing_rad_s, tau, qd, qdd, tau_motor, p_axis)
}

/// The loop of [`PowerModel::axis_power_lanes`] for the compilation target's baseline
/// instructions, inlined into [`axes_power_lanes_avx`] as well.
#[inline(always)]
fn axes_power_lanes(
    axes: &[AxisParams],
    smoothing_rad_s: f64,
    tau: &[LaneValues],
    qd: &[LaneValues],
    qdd: &[LaneValues],
    tau_motor: &mut [LaneValues],
    p_axis: &mut [LaneValues],
) {
    let inv_s = 1.0 / smoothing_rad_s;
    // Loops over the lanes rather than `std::array::from_fn` closures: one of those was compiled
    // out of line for the baseline instructions (SSE2) even when called from the AVX-512 build
    // (perf: `core::array::try_from_fn`, 1.3-1.9 % of the scan).
    for (i, a) in axes.iter().enumerate() {
        let (tau_i, qd_i, qdd_i) = (&tau[i], &qd[i], &qdd[i]);
        let (mut w, mut x) = ([0.0; LANES], [0.0; LANES]);
        for ((w, x), qd) in w.iter_mut().zip(&mut x).zip(qd_i) {
            *w = a.ratio * qd;
            *x = *w * inv_s;
        }
        let sgn_w = smoothed_sign_lanes(&x);
        // `friction_torque`'s level, its match taken once per axis rather than per lane.
        let mut level = [a.coulomb; LANES];
        if let Some((excess, inv_speed)) = a.stribeck {
            for (level, w) in level.iter_mut().zip(&w) {
                let x = w * inv_speed;
                *level = a.coulomb + excess * (-x * x).exp();
            }
        }
        let lanes = tau_i.iter().zip(qdd_i).zip(&w).zip(&sgn_w).zip(&level);
        let outs = tau_motor[i].iter_mut().zip(p_axis[i].iter_mut());
        for ((tm_out, p_out), ((((tau, qdd), w), sgn_w), level)) in outs.zip(lanes) {
            let drive = 0.5 * (1.0 + tau.signum() * sgn_w);
            let load = tau / a.ratio * (drive / a.efficiency + (1.0 - drive) * a.efficiency);
            let tm = load + a.rotor_inertia_ratio * qdd + (level * sgn_w + a.viscous * w);
            let current = tm / a.kt;
            *tm_out = tm;
            *p_out = tm * w + a.three_phase_resistance * current * current + a.drive_loss;
        }
    }
}

#[derive(Clone, Copy, Debug)]
struct AxisParams {
    ratio: f64,
    efficiency: f64,
    rotor_inertia: f64,
    /// `rotor_inertia · ratio`, hoisted: the product [`PowerModel::axis_power`] evaluates first.
    rotor_inertia_ratio: f64,
    coulomb: f64,
    viscous: f64,
    /// Stribeck friction: (static minus Coulomb level, 1 / Stribeck speed), motor side.
    stribeck: Option<(f64, f64)>,
    kt: f64,
    resistance: f64,
    /// `3 · resistance` (three phases), hoisted like `rotor_inertia_ratio`.
    three_phase_resistance: f64,
    drive_loss: f64,
    rated: f64,
    peak: f64,
}

/// One axis of the drive model rearranged for batched evaluation (same model as
/// [`PowerModel::axis_power`], equal to rounding): with `ω = ratio · qd` and `t = tanh(ω/ωs)`,
///
/// - `τ_load = τ · load_even + |τ| · t · load_odd`, since `τ/r · (w/η + (1-w)η)` with
///   `w = ½(1 + sgn(τ) t)` is `τ/r · ½(1/η + η) + sgn(τ) τ t/r · ½(1/η - η)`;
/// - `τ_motor = τ_load + rotor_inertia · ratio · qdd + coulomb · t + viscous · ω`;
/// - `p = τ_motor ω + copper · τ_motor² + drive_loss`, with `copper = 3R/Kt²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisCoefficients {
    pub ratio: f64,
    /// `½(1/η + η)/r`.
    pub load_even: f64,
    /// `½(1/η - η)/r`.
    pub load_odd: f64,
    pub rotor_inertia: f64,
    pub coulomb: f64,
    pub viscous: f64,
    /// `3R/Kt²` (W per (N·m)²).
    pub copper: f64,
    pub drive_loss: f64,
}

/// The power model of one robot: drive data (if any) and the regeneration policy.
#[derive(Clone, Debug)]
pub struct PowerModel {
    axes: Option<Vec<AxisParams>>,
    /// Joint-to-motor coupling `C` and `C^-T` (row-major, n x n), from the drives file.
    coupling: Option<Coupling>,
    smoothing_rad_s: f64,
    pub regen: Regen,
    /// Standby power (W), reported apart from motor energy.
    pub standby_power_w: f64,
    /// Braking energy the DC link holds (J); used by `Regen::DcLink`.
    pub dc_link_capacity_j: f64,
}

impl PowerModel {
    pub fn new(drives: Option<&Drives>, regen: Regen) -> PowerModel {
        PowerModel {
            axes: drives.map(|d| {
                d.axis
                    .iter()
                    .map(|a| AxisParams {
                        ratio: a.gear_ratio,
                        efficiency: a.gear_efficiency,
                        rotor_inertia: a.rotor_inertia_kg_m2,
                        rotor_inertia_ratio: a.rotor_inertia_kg_m2 * a.gear_ratio,
                        coulomb: a.coulomb_friction_nm,
                        viscous: a.viscous_friction_nm_s_per_rad,
                        stribeck: stribeck_params(a),
                        kt: a.torque_constant_nm_per_a,
                        resistance: a.winding_resistance_ohm,
                        three_phase_resistance: 3.0 * a.winding_resistance_ohm,
                        drive_loss: a.drive_loss_w,
                        rated: a.rated_torque_nm,
                        peak: a.peak_torque_nm,
                    })
                    .collect()
            }),
            coupling: drives.and_then(Coupling::from_drives),
            smoothing_rad_s: drives.map(|d| d.friction_smoothing_rad_s).unwrap_or(0.5).max(1e-9),
            regen,
            standby_power_w: drives.map(|d| d.standby_power_w).unwrap_or(0.0),
            dc_link_capacity_j: drives.and_then(|d| d.dc_link.as_ref()).map_or(0.0, |l| l.capacity_j()),
        }
    }

    /// [`PowerModel::new`], refusing `Regen::DcLink` without a `[dc_link]` in the drives file.
    pub fn try_new(drives: Option<&Drives>, regen: Regen) -> Result<PowerModel, String> {
        if regen == Regen::DcLink && drives.and_then(|d| d.dc_link.as_ref()).is_none() {
            return Err(
                "--regen dc-link needs the DC link's data: add [dc_link] capacitance_f, voltage_min_v, voltage_max_v to the drives file"
                    .into(),
            );
        }
        Ok(PowerModel::new(drives, regen))
    }

    /// Energy drawn from the supply over one sample interval whose bus energy is `bus_j` (the
    /// trapezoid of the bus power after [`PowerModel::total`]), updating `stored_j`, the DC link's
    /// braking energy: only `Regen::DcLink` stores and reuses it.
    #[inline]
    pub fn supply_energy(&self, bus_j: f64, stored_j: &mut f64) -> f64 {
        if self.regen != Regen::DcLink {
            return bus_j;
        }
        if bus_j >= 0.0 {
            let reused = bus_j.min(*stored_j);
            *stored_j -= reused;
            bus_j - reused
        } else {
            *stored_j = (*stored_j - bus_j).min(self.dc_link_capacity_j);
            0.0
        }
    }

    /// Energy drawn from the supply over one cycle whose sample intervals have the bus energies
    /// `bus_j`, in the cyclic steady state: the sum for every policy but `Regen::DcLink`; for it,
    /// the link starts the cycle with [`DcLinkCycle::steady_state_j`] (what it holds at the end).
    pub fn cycle_supply_energy<I>(&self, bus_j: I) -> f64
    where
        I: Iterator<Item = f64> + Clone,
    {
        if self.regen != Regen::DcLink {
            return bus_j.sum();
        }
        let mut cycle = DcLinkCycle::new(self.dc_link_capacity_j);
        bus_j.clone().for_each(|b| cycle.step(b));
        let mut stored_j = cycle.steady_state_j();
        bus_j.map(|b| self.supply_energy(b, &mut stored_j)).sum()
    }

    pub fn has_drives(&self) -> bool {
        self.axes.is_some()
    }

    /// One line for outputs saying which model produced the numbers.
    pub fn describe(&self) -> &'static str {
        if self.has_drives() {
            "drive model (gear, friction, rotor inertia, copper and drive losses)"
        } else {
            "rigid-body mechanical power only (no drives file: no friction, motor or drive losses)"
        }
    }

    /// Rated and peak motor torque of axis `i` (N·m), if drive data is present.
    pub fn torque_ratings(&self, i: usize) -> Option<(f64, f64)> {
        self.axes.as_ref().map(|a| (a[i].rated, a[i].peak))
    }

    /// Motor-side torque and electrical power of every axis, and the total after the regeneration
    /// policy. Without drives, `tau_motor` is the joint torque and `p_axis` is `τ qd`.
    #[inline]
    pub fn axis_power(&self, tau: &[f64], qd: &[f64], qdd: &[f64], tau_motor: &mut [f64], p_axis: &mut [f64]) -> f64 {
        match &self.axes {
            None => {
                for i in 0..tau.len() {
                    tau_motor[i] = tau[i];
                    p_axis[i] = tau[i] * qd[i];
                }
            }
            Some(axes) => {
                let inv_s = 1.0 / self.smoothing_rad_s;
                for (i, a) in axes.iter().enumerate() {
                    // What motor i sees: its own joint's values, or the coupled combinations.
                    let (tau_i, qd_i, qdd_i) = match &self.coupling {
                        None => (tau[i], qd[i], qdd[i]),
                        Some(c) => c.motor_side(i, tau, qd, qdd),
                    };
                    let w = a.ratio * qd_i;
                    let sgn_w = smoothed_sign(w * inv_s);
                    let drive = 0.5 * (1.0 + tau_i.signum() * sgn_w);
                    let load = tau_i / a.ratio * (drive / a.efficiency + (1.0 - drive) * a.efficiency);
                    let tm = load + a.rotor_inertia_ratio * qdd_i + friction_torque(a, w, sgn_w);
                    let current = tm / a.kt;
                    tau_motor[i] = tm;
                    p_axis[i] = tm * w + a.three_phase_resistance * current * current + a.drive_loss;
                }
            }
        }
        self.total(p_axis)
    }

    /// [`Self::axis_power`]'s motor torques and axis powers of [`LANES`] samples at once
    /// (joint-major: `tau[i][l]` is joint `i` at sample `l`), the same operations per lane but for
    /// the friction's smoothed sign ([`smoothed_sign_lanes`], within 4 ulp of libm's `tanh`, 8
    /// below 5e-8); the total is left to [`Self::total`] per sample. `false`, with nothing
    /// written, where this form does not apply: without drive data, with a joint coupling, or
    /// with a drive count other than the joint count.
    pub(crate) fn axis_power_lanes(
        &self,
        tau: &[LaneValues],
        qd: &[LaneValues],
        qdd: &[LaneValues],
        tau_motor: &mut [LaneValues],
        p_axis: &mut [LaneValues],
    ) -> bool {
        let Some(axes) = &self.axes else {
            return false;
        };
        // One drive per joint (the loader's rule; a hand-built model may differ): then every
        // output is written, as in `axis_power`.
        if self.coupling.is_some()
            || [qd.len(), qdd.len(), tau_motor.len(), p_axis.len()] != [tau.len(); 4]
            || axes.len() != tau.len()
        {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::has_avx512f() {
            // SAFETY: the CPU has AVX-512F and what enabling it implies, just checked.
            unsafe { axes_power_lanes_avx512(axes, self.smoothing_rad_s, tau, qd, qdd, tau_motor, p_axis) };
            return true;
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, just checked.
            unsafe { axes_power_lanes_avx(axes, self.smoothing_rad_s, tau, qd, qdd, tau_motor, p_axis) };
            return true;
        }
        axes_power_lanes(axes, self.smoothing_rad_s, tau, qd, qdd, tau_motor, p_axis);
        true
    }

    /// Width of the `tanh` smoothing of the friction and gear-direction signs (motor side, rad/s).
    pub fn smoothing_rad_s(&self) -> f64 {
        self.smoothing_rad_s
    }

    /// Axis `i`'s drive model as [`AxisCoefficients`], for evaluating many parameter sets along
    /// one motion; `None` for an axis the drive data does not have. Without drive data: the
    /// rigid-body power `τ qd` (ratio 1, load factor 1, no losses).
    pub fn axis_coefficients(&self, i: usize) -> Option<AxisCoefficients> {
        match &self.axes {
            None => Some(AxisCoefficients {
                ratio: 1.0,
                load_even: 1.0,
                load_odd: 0.0,
                rotor_inertia: 0.0,
                coulomb: 0.0,
                viscous: 0.0,
                copper: 0.0,
                drive_loss: 0.0,
            }),
            Some(axes) => axes.get(i).map(|a| AxisCoefficients {
                ratio: a.ratio,
                load_even: 0.5 * (1.0 / a.efficiency + a.efficiency) / a.ratio,
                load_odd: 0.5 * (1.0 / a.efficiency - a.efficiency) / a.ratio,
                rotor_inertia: a.rotor_inertia,
                coulomb: a.coulomb,
                viscous: a.viscous,
                copper: 3.0 * a.resistance / (a.kt * a.kt),
                drive_loss: a.drive_loss,
            }),
        }
    }

    /// Total power of the axis powers under the regeneration policy.
    #[inline]
    pub fn total(&self, p_axis: &[f64]) -> f64 {
        match self.regen {
            Regen::DcBus => p_axis.iter().sum::<f64>().max(0.0),
            Regen::None => p_axis.iter().map(|p| p.max(0.0)).sum(),
            // The DC link's storage acts over sample intervals (`supply_energy`): the net bus power.
            Regen::Full | Regen::DcLink => p_axis.iter().sum(),
        }
    }

    /// [`Self::total`] of every lane (`p_axis[i][l]` is axis `i` at sample `l`): the same
    /// operations in the same order per lane (the sum from -0.0, as `Iterator::sum`'s), so the
    /// same bits (tested).
    #[inline]
    pub(crate) fn total_lanes(&self, p_axis: &[LaneValues]) -> LaneValues {
        let mut sum = [-0.0f64; LANES];
        let clip = self.regen == Regen::None;
        for p in p_axis {
            for (s, x) in sum.iter_mut().zip(p) {
                *s += if clip { x.max(0.0) } else { *x };
            }
        }
        if self.regen == Regen::DcBus {
            sum.iter_mut().for_each(|s| *s = s.max(0.0));
        }
        sum
    }

    /// The share of an axis's power that counts in its own energy: all of it, except under
    /// `Regen::None` where negative power is lost.
    #[inline]
    pub fn axis_share(&self, p: f64) -> f64 {
        if self.regen == Regen::None {
            p.max(0.0)
        } else {
            p
        }
    }
}

/// The DC link's stored energy over one cycle as a map of what it holds at the start, `x`.
/// Each sample interval with bus energy `b` maps `x` to `clamp(x - b, 0, capacity)` (braking
/// charges it up to its capacity, driving draws on it before the supply), and a composition of
/// such maps is again one, `x ↦ clamp(x + shift, low, high)`: composing with the next interval
/// gives `shift - b`, `clamp(low - b, 0, C)` and `clamp(high - b, 0, C)`. The map is monotone, so
/// repeating the cycle from an empty link raises the start charge to the least fixed point: `high`
/// when the cycle gains charge (`shift > 0`: the clamp at `high` is reached), else `low`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DcLinkCycle {
    capacity_j: f64,
    shift_j: f64,
    low_j: f64,
    high_j: f64,
}

impl DcLinkCycle {
    /// The identity on `[0, capacity]` (a cycle without intervals).
    pub fn new(capacity_j: f64) -> DcLinkCycle {
        let capacity_j = capacity_j.max(0.0);
        DcLinkCycle {
            capacity_j,
            shift_j: 0.0,
            low_j: 0.0,
            high_j: capacity_j,
        }
    }

    /// Appends a sample interval with bus energy `bus_j` (J, negative when braking).
    #[inline]
    pub fn step(&mut self, bus_j: f64) {
        self.shift_j -= bus_j;
        // max/min rather than clamp: a NaN bus energy propagates instead of panicking.
        self.low_j = (self.low_j - bus_j).max(0.0).min(self.capacity_j);
        self.high_j = (self.high_j - bus_j).max(0.0).min(self.capacity_j);
    }

    /// The stored energy at the end of the cycle for `start_j` at its start.
    pub fn end_j(&self, start_j: f64) -> f64 {
        (start_j + self.shift_j).max(self.low_j).min(self.high_j)
    }

    /// The energy the link holds at the start (and end) of a cycle in the steady state reached
    /// from an empty link.
    pub fn steady_state_j(&self) -> f64 {
        if self.shift_j > 0.0 {
            self.high_j
        } else {
            self.low_j
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ps_model::math::ulps;

    #[test]
    fn the_smoothed_sign_is_tanh_bit_for_bit() {
        // Around the cut-off, far beyond it, near zero, and the non-finite cases.
        let mut xs = vec![
            0.0,
            -0.0,
            1e-300,
            0.5,
            19.0,
            21.999999999999996,
            22.0,
            22.000000000000004,
            1e300,
        ];
        xs.extend((0..20_000).map(|k| k as f64 * 0.002));
        xs.extend([f64::INFINITY, f64::MAX]);
        for x in xs.iter().flat_map(|&x| [x, -x]) {
            assert_eq!(smoothed_sign(x).to_bits(), x.tanh().to_bits(), "x = {x:e}");
        }
        assert!(smoothed_sign(f64::NAN).is_nan());
    }

    /// [`smoothed_sign_lanes`] against libm's `tanh` in every lane, beside saturated and
    /// unsaturated lanes: uniformly over |x| <= 25 (past the saturation), at log-uniform
    /// magnitudes from 1e-300, around wide's and our cut-offs; ±1 and NaN exactly.
    #[test]
    fn the_smoothed_sign_of_the_lanes_is_tanh_within_the_bound() {
        use rand::{rngs::SmallRng, Rng, SeedableRng};
        let mut rng = SmallRng::seed_from_u64(29);
        let mut xs: Vec<f64> = (0..2_000_000).map(|_| rng.random_range(-25.0..25.0)).collect();
        xs.extend((0..1_000_000).map(|_| {
            let m = 10f64.powf(rng.random_range(-300.0..TANH_SATURATION.log10()));
            if rng.random_bool(0.5) {
                m
            } else {
                -m
            }
        }));
        for cut in [5e-8, 1e-7, 0.5, 19.062, TANH_SATURATION] {
            let bits = f64::to_bits(cut);
            xs.extend((bits - 8..=bits + 8).flat_map(|b| [f64::from_bits(b), -f64::from_bits(b)]));
        }
        xs.extend([0.0, -0.0, 5e-324, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, 1e300]);
        let (mut by_ulps, mut worst, mut at, mut worst_above) = ([0usize; 4], 0, 0.0, 0);
        for (k, chunk) in xs.chunks(LANES).enumerate() {
            // Every other batch beside a saturated lane, which must not change the others.
            let mut x = [if k % 2 == 0 { 30.0 } else { 0.3 }; LANES];
            x[..chunk.len()].copy_from_slice(chunk);
            let got = smoothed_sign_lanes(&x);
            for l in 0..LANES {
                let want = x[l].tanh();
                if want.abs() == 1.0 || x[l] == 0.0 {
                    assert_eq!(got[l].to_bits(), want.to_bits(), "tanh({:e})", x[l]);
                }
                let d = ulps(got[l], want);
                by_ulps[(d as usize).min(3)] += 1;
                if d > worst {
                    (worst, at) = (d, x[l]);
                }
                if x[l].abs() >= WIDE_TANH_IDENTITY_BELOW {
                    worst_above = worst_above.max(d);
                }
            }
        }
        eprintln!(
            "smoothed_sign_lanes: {} values 0/1/2/more ulp off {by_ulps:?}, at most {worst} (at {at:e}), from |x| {WIDE_TANH_IDENTITY_BELOW:e} on at most {worst_above}",
            xs.len()
        );
        assert!(worst <= SMOOTHED_SIGN_MAX_ULPS, "{worst} ulp at {at:e}");
        assert!(worst_above <= SMOOTHED_SIGN_MAX_ULPS_ABOVE, "{worst_above} ulp");
        let mut x = [0.3; LANES];
        x[3] = f64::NAN;
        let got = smoothed_sign_lanes(&x);
        assert!(got[3].is_nan() && got[4] == smoothed_sign_lanes(&[0.3; LANES])[4]);
    }
    /// [`expm1_polynomial_lanes`] gives [`expm1_polynomial`]'s bits in every lane, over the
    /// reduced arguments' range (|v| <= ln 2 / 2) and beyond, signed zeros and subnormals included.
    #[test]
    fn the_lanes_expm1_polynomial_is_the_scalar_one_bit_for_bit() {
        use rand::{rngs::SmallRng, Rng, SeedableRng};
        let mut rng = SmallRng::seed_from_u64(37);
        for round in 0..50_000 {
            let range = if round % 2 == 0 { 0.35 } else { 3.0 };
            let mut v: LaneValues = std::array::from_fn(|_| rng.random_range(-range..range));
            if round % 7 == 0 {
                v[round % LANES] = [0.0, -0.0, 5e-324, -1e-310][round % 4];
            }
            let got = expm1_polynomial_lanes(&v);
            for (g, x) in got.iter().zip(&v) {
                assert_eq!(g.to_bits(), expm1_polynomial(*x).to_bits(), "at {x:e}");
            }
        }
    }

    /// [`PowerModel::total_lanes`] gives [`PowerModel::total`]'s bits in every lane under every
    /// policy, with signed zeros, mixed signs and non-finite powers among the axes.
    #[test]
    fn the_total_of_the_lanes_is_the_total_of_each_sample_bit_for_bit() {
        use rand::{rngs::SmallRng, Rng, SeedableRng};
        let mut rng = SmallRng::seed_from_u64(61);
        for regen in [Regen::DcBus, Regen::None, Regen::Full, Regen::DcLink] {
            let power = PowerModel::new(None, regen);
            for round in 0..3_000 {
                let n = [6, 1, 7, 0][round % 4];
                let p: Vec<LaneValues> = (0..n)
                    .map(|_| {
                        std::array::from_fn(|_| match rng.random_range(0..20) {
                            0 => 0.0,
                            1 => -0.0,
                            2 if round % 7 == 0 => f64::NAN,
                            3 if round % 5 == 0 => f64::NEG_INFINITY,
                            _ => rng.random_range(-500.0..500.0),
                        })
                    })
                    .collect();
                let got = power.total_lanes(&p);
                for (l, got) in got.iter().enumerate() {
                    let sample: Vec<f64> = p.iter().map(|p| p[l]).collect();
                    let want = power.total(&sample);
                    assert!(
                        got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                        "{regen}: {got:e} against {want:e} at {sample:?}"
                    );
                }
            }
        }
    }

    /// [`tanh_lanes`] against `wide`'s `f64x8::tanh`, which it copies: the same bits in every lane
    /// (NaN where it is NaN), at random arguments over |x| <= 25, log-uniform magnitudes, around
    /// the cut-offs, with the lanes of a batch mixed (some saturated, some below `exp_m1`'s -1
    /// cut-off) and all alike (`wide`'s early returns). `wide` fuses its `mul_add` where the `fma`
    /// feature is compiled in: only without it are its bits the reference.
    #[test]
    fn tanh_lanes_gives_the_bits_of_wides_tanh() {
        use rand::{rngs::SmallRng, Rng, SeedableRng};
        if cfg!(target_feature = "fma") {
            eprintln!("wide fuses under the fma feature: its bits are not tanh_lanes' reference here");
            return;
        }
        let mut rng = SmallRng::seed_from_u64(53);
        let mut xs: Vec<f64> = (0..1_000_000).map(|_| rng.random_range(-25.0..25.0)).collect();
        xs.extend((0..500_000).map(|_| {
            let m = 10f64.powf(rng.random_range(-300.0..2.0));
            if rng.random_bool(0.5) {
                m
            } else {
                -m
            }
        }));
        // Batches all in one region: all above wide's one (its early return), all above
        // exp_m1's -1 cut-off (its early return), all near it, all small.
        for (low, high) in [(19.07, 30.0), (18.72, 19.062), (18.5, 19.0), (1e-9, 4e-8)] {
            xs.extend((0..80_000).map(|_| rng.random_range(low..high) * if rng.random_bool(0.5) { 1.0 } else { -1.0 }));
        }
        for cut in [
            WIDE_TANH_IDENTITY_BELOW,
            WIDE_TANH_ONE_ABOVE,
            -WIDE_EXPM1_MINUS_ONE_BELOW / 2.0,
            0.5,
        ] {
            let bits = f64::to_bits(cut);
            xs.extend((bits - 8..=bits + 8).flat_map(|b| [f64::from_bits(b), -f64::from_bits(b)]));
        }
        xs.extend([
            0.0,
            -0.0,
            5e-324,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::NAN,
            400.0,
            800.0,
        ]);
        for chunk in xs.chunks(LANES) {
            let mut x = [0.7; LANES];
            x[..chunk.len()].copy_from_slice(chunk);
            let (got, want) = (tanh_lanes(&x), wide::f64x8::new(x).tanh().to_array());
            for l in 0..LANES {
                assert!(
                    got[l].to_bits() == want[l].to_bits() || (got[l].is_nan() && want[l].is_nan()),
                    "tanh({:e}): {:e} against wide's {:e}",
                    x[l],
                    got[l],
                    want[l]
                );
            }
        }
    }

    /// `axis_power_lanes` (the AVX-512 or AVX loop where the CPU has it) and the AVX loop give the
    /// baseline loop's bits, at
    /// random lane states of the bundled robot's drives, saturated and unsaturated friction signs,
    /// and with Stribeck friction.
    #[test]
    fn the_avx_drive_loop_gives_the_portable_bits() {
        use rand::{rngs::SmallRng, Rng, SeedableRng};
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let robot = ps_model::load_urdf(
            &root.join("robots/irb1600/irb1600_10_12.urdf"),
            &ps_model::UrdfOptions::default(),
        )
        .unwrap();
        let mut drives = Drives::load(&root.join("robots/irb1600/irb1600_10_12.drives.toml"), &robot).unwrap();
        let plain = PowerModel::new(Some(&drives), Regen::Full);
        drives.axis[1].static_friction_nm = Some(drives.axis[1].coulomb_friction_nm * 1.5);
        drives.axis[1].stribeck_speed_rad_s = Some(2.0);
        let stribeck = PowerModel::new(Some(&drives), Regen::Full);
        let mut rng = SmallRng::seed_from_u64(31);
        let n = robot.joints.len();
        for round in 0..2_000 {
            let power = if round % 2 == 0 { &plain } else { &stribeck };
            // Half the rounds slow (friction signs below saturation), half fast.
            let speed = if round % 4 < 2 { 0.01 } else { 3.0 };
            let mut lanes = |scale: f64| -> Vec<LaneValues> {
                (0..n)
                    .map(|_| std::array::from_fn(|_| rng.random_range(-scale..scale)))
                    .collect()
            };
            let (tau, qd, qdd) = (lanes(500.0), lanes(speed), lanes(20.0));
            let (mut tm, mut p) = (vec![[0.0; LANES]; n], vec![[0.0; LANES]; n]);
            assert!(power.axis_power_lanes(&tau, &qd, &qdd, &mut tm, &mut p));
            let (mut tm_portable, mut p_portable) = (vec![[0.0; LANES]; n], vec![[0.0; LANES]; n]);
            let axes = power.axes.as_deref().unwrap();
            axes_power_lanes(
                axes,
                power.smoothing_rad_s,
                &tau,
                &qd,
                &qdd,
                &mut tm_portable,
                &mut p_portable,
            );
            let bits = |v: &[LaneValues]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<u64>>();
            assert_eq!(bits(&tm), bits(&tm_portable), "round {round}");
            assert_eq!(bits(&p), bits(&p_portable), "round {round}");
            // The AVX loop too where the dispatch took AVX-512.
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU has AVX, just checked.
                unsafe { axes_power_lanes_avx(axes, power.smoothing_rad_s, &tau, &qd, &qdd, &mut tm, &mut p) };
                assert_eq!(bits(&tm), bits(&tm_portable), "AVX, round {round}");
                assert_eq!(bits(&p), bits(&p_portable), "AVX, round {round}");
            }
        }
    }
}
