//! Energy of a joint trajectory: inverse dynamics, drive model and trapezoidal integration,
//! streamed sample by sample so the scan's hot loop allocates nothing.

use crate::drive::{PowerModel, Regen};
use crate::lanes::{rnea_lanes, run_lane_kernel, LaneData, LaneKernel, LaneValues, LANES};
use crate::rnea::{rnea, DynamicsData, DynamicsModel};

/// One sample for [`EnergyWorkspace::push_samples`]: time (s), `q`, `qd`, `qdd`.
pub type Sample<'a> = (f64, &'a [f64], &'a [f64], &'a [f64]);

/// A sampled joint trajectory, row-major (`q[k * dof + i]` is joint `i` at sample `k`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointTrajectory {
    pub dof: usize,
    /// s, strictly increasing
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
}

impl JointTrajectory {
    pub fn len(&self) -> usize {
        self.t.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    pub fn sample(&self, k: usize) -> (&[f64], &[f64], &[f64]) {
        let r = k * self.dof..(k + 1) * self.dof;
        (&self.q[r.clone()], &self.qd[r.clone()], &self.qdd[r])
    }

    /// Checks that the trajectory has `dof` joints and `dof` values per sample in `q`, `qd`
    /// and `qdd` (its fields are public, so a hand-built one can be inconsistent).
    pub fn check_shape(&self, dof: usize) -> Result<(), crate::DynamicsError> {
        let n = self.len();
        if self.dof != dof {
            return Err(crate::DynamicsError::Shape(format!(
                "the trajectory has {} joints, the robot {dof}",
                self.dof
            )));
        }
        for (name, v) in [("q", &self.q), ("qd", &self.qd), ("qdd", &self.qdd)] {
            if v.len() != n * dof {
                return Err(crate::DynamicsError::Shape(format!(
                    "the trajectory's {name} has {} values, {n} samples x {dof} joints need {}",
                    v.len(),
                    n * dof
                )));
            }
        }
        Ok(())
    }

    /// Fills `qd` and `qdd` from `q` by [`central_differences`]. Needs at least 3 samples
    /// (fewer give zeros).
    pub fn differentiate(&mut self) {
        let (n, d) = (self.len(), self.dof);
        self.qd.resize(n * d, 0.0);
        self.qdd.resize(n * d, 0.0);
        central_differences(&self.t, &self.q, d, &mut self.qd, &mut self.qdd);
    }
}

/// First and second derivatives of `y` (row-major, `dof` columns) over the (possibly non-uniform)
/// grid `x`: second-order three-point formulas inside; at each end the one-sided three-point
/// formula for the first derivative and the neighbour's second derivative. With fewer than 3
/// points both are zero. Inside, each row takes the reciprocals of its spacings once: within a
/// few EPSILON of the quotients (see the test) for spacings whose reciprocals are finite; a
/// spacing below about 5.6e-309 (subnormal; the scan's samples and timing nodes are far above)
/// gives infinities.
pub fn central_differences(x: &[f64], y: &[f64], dof: usize, d1: &mut [f64], d2: &mut [f64]) {
    let (n, d) = (x.len(), dof);
    if d == 0 {
        return;
    }
    if n < 3 {
        d1[..n * d].iter_mut().for_each(|v| *v = 0.0);
        d2[..n * d].iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    // Six joints (every bundled robot) get a copy of the loop with the row length known, which
    // the compiler unrolls and packs two values per instruction: the same operations per value.
    // Compiled for AVX where the CPU has it ([`run_lane_kernel`]; the same operations in wider
    // registers, with three-operand instructions instead of register copies). Measured
    // (callgrind, the 100 mm scan): 59 -> 45 M instructions.
    run_lane_kernel(InteriorDifferences { x, y, d, d1, d2 });
    // Ends: derivative of the parabola through the first (last) three points.
    for (k, k1, k2) in [(0, 1, 2), (n - 1, n - 2, n - 3)] {
        let (t0, t1, t2) = (x[k], x[k1], x[k2]);
        let l0 = (2.0 * t0 - t1 - t2) / ((t0 - t1) * (t0 - t2));
        let l1 = (t0 - t2) / ((t1 - t0) * (t1 - t2));
        let l2 = (t0 - t1) / ((t2 - t0) * (t2 - t1));
        for i in 0..d {
            d1[k * d + i] = y[k * d + i] * l0 + y[k1 * d + i] * l1 + y[k2 * d + i] * l2;
            d2[k * d + i] = d2[k1 * d + i];
        }
    }
}

/// Lane `l` of each of `lanes` (joint-major) set to the values of one sample: for `N` joints
/// (all slices `N` long) or, `N` being 0, for the slices' own (equal) length.
#[inline(always)]
fn set_lane<const N: usize>(lanes: [&mut [LaneValues]; 3], values: [&[f64]; 3], l: usize) {
    for (lanes, values) in lanes.into_iter().zip(values) {
        let len = if N == 0 { lanes.len() } else { N };
        for (lane, v) in lanes[..len].iter_mut().zip(&values[..len]) {
            lane[l] = *v;
        }
    }
}

/// The row length [`central_differences`] and [`set_lane`] specialise for.
const SIX_JOINTS: usize = 6;

/// The interior rows of [`central_differences`] as a [`LaneKernel`] (`x.len() >= 3`, `d > 0`).
struct InteriorDifferences<'a> {
    x: &'a [f64],
    y: &'a [f64],
    d: usize,
    d1: &'a mut [f64],
    d2: &'a mut [f64],
}

impl LaneKernel for InteriorDifferences<'_> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        let Self { x, y, d, d1, d2 } = self;
        if d == SIX_JOINTS {
            interior_differences(x, y, SIX_JOINTS, d1, d2);
        } else {
            interior_differences(x, y, d, d1, d2);
        }
    }
}

/// The interior rows of [`central_differences`] (`x.len() >= 3`, `d > 0`).
#[inline(always)]
fn interior_differences(x: &[f64], y: &[f64], d: usize, d1: &mut [f64], d2: &mut [f64]) {
    let n = x.len();
    // Row slices rather than `k * d + i` indexing: no index arithmetic or bounds check per value.
    let rows = y[..n * d].chunks_exact(d);
    let interior = rows
        .clone()
        .zip(rows.clone().skip(1))
        .zip(rows.skip(2))
        .zip(x.windows(3))
        .zip(d1[d..(n - 1) * d].chunks_exact_mut(d))
        .zip(d2[d..(n - 1) * d].chunks_exact_mut(d));
    for (((((ym, y0), yp), xs), d1_row), d2_row) in interior {
        let (hm, hp) = (xs[1] - xs[0], xs[2] - xs[1]);
        let h = hm + hp;
        // Every joint of a row shares the two spacings: three divisions per row instead of four
        // per value (a division costs several multiplications' latency and throughput). Each
        // reciprocal adds one rounding: within [`DIFFERENCE_ROUNDING_BOUND`] of the quotients.
        let (inv_hm, inv_hp, inv_h) = (1.0 / hm, 1.0 / hp, 1.0 / h);
        let (weight_m, weight_p, two_inv_h) = (hp * inv_h, hm * inv_h, 2.0 * inv_h);
        for ((((a, b), c), v1), v2) in ym.iter().zip(y0).zip(yp).zip(d1_row.iter_mut()).zip(d2_row.iter_mut()) {
            let (sm, sp) = ((b - a) * inv_hm, (c - b) * inv_hp);
            *v1 = sm * weight_m + sp * weight_p;
            *v2 = (sp - sm) * two_inv_h;
        }
    }
}

/// How far [`central_differences`]' interior values may lie from the quotients they replace,
/// `(sm hp + sp hm) / h` and `2 (sp - sm) / h` with `sm = (b - a) / hm`, `sp = (c - b) / hp` each
/// a division, in `f64::EPSILON` times the larger slope `S = max(|sm|, |sp|)` (for the second
/// derivative, times `2 / h` too). To first order in the unit roundoff `u = EPSILON / 2`: a slope
/// by reciprocal carries 2u against the quotient's u; the first derivative then 6u (slopes 2u,
/// weights 2u, product and sum) against 4u (slopes, products, sum, division), at most 5 EPSILON
/// apart; the second derivative 10u (slopes 4u, difference 2u, reciprocal and product 2 x 2u)
/// against 6u, at most 8 EPSILON apart. The test below asserts the bound on random and uniform
/// grids.
#[cfg(test)]
const DIFFERENCE_ROUNDING_BOUND: f64 = 10.0;

/// Per-sample results, overwritten at every [`EnergyWorkspace::push`].
#[derive(Clone, Debug)]
pub struct SampleOutput {
    /// Rigid-body joint torque (gravity and tool included, no friction or rotor inertia), N·m.
    pub tau: Vec<f64>,
    /// Motor-side torque (N·m); the joint torque when there is no drive data.
    pub tau_motor: Vec<f64>,
    /// Electrical power per axis (W), signed.
    pub p_axis: Vec<f64>,
    /// Total power after the regeneration policy (W).
    pub p_total: f64,
    /// Energy integrated up to this sample (J).
    pub energy: f64,
}

/// The energy summary of one trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergySummary {
    /// Total motor energy over the trajectory (J), after the regeneration policy.
    pub energy_j: f64,
    /// Net energy per axis (J); under `--regen none` the positive part only.
    pub energy_axis_j: Vec<f64>,
    pub duration_s: f64,
    pub peak_power_w: f64,
    /// energy / duration
    pub mean_power_w: f64,
    /// RMS of the rigid-body joint torque per axis (N·m).
    pub rms_torque_nm: Vec<f64>,
    /// Peak |motor torque| per axis (N·m).
    pub peak_motor_torque_nm: Vec<f64>,
    /// RMS motor torque per axis (N·m).
    pub rms_motor_torque_nm: Vec<f64>,
    /// Standby energy over the duration (J), not included in `energy_j`.
    pub standby_energy_j: f64,
    pub samples: usize,
}

/// Which computed quantity of an energy integration went non-finite.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnergyQuantity {
    JointTorque,
    MotorTorque,
    AxisPower,
    TotalPower,
    Energy,
    /// The running integral of a squared torque (for the RMS values).
    TorqueSquareIntegral,
}

impl std::fmt::Display for EnergyQuantity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EnergyQuantity::JointTorque => "joint torque",
            EnergyQuantity::MotorTorque => "motor torque",
            EnergyQuantity::AxisPower => "axis power",
            EnergyQuantity::TotalPower => "total power",
            EnergyQuantity::Energy => "energy",
            EnergyQuantity::TorqueSquareIntegral => "torque-squared integral",
        })
    }
}

/// The physics of a trajectory produced NaN or infinity: the first sample and quantity where it
/// happened. Usually the inputs are absurd (a huge mass, gear ratio or velocity, a tiny
/// efficiency or time step); a non-finite result is never reported as an energy.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "{quantity}{} is {value} at sample {sample} (t = {t_s} s): the inputs (masses, drive data, joint velocities, time steps) are outside any physical range",
    axis.map(|a| format!(" of axis {}", a + 1)).unwrap_or_default()
)]
pub struct NonFiniteEnergy {
    /// 0-based sample index.
    pub sample: usize,
    pub t_s: f64,
    pub quantity: EnergyQuantity,
    /// 0-based axis, when the quantity is per axis.
    pub axis: Option<usize>,
    pub value: f64,
}

/// Per-thread state: dynamics scratch, the current sample's outputs and running integrals.
#[derive(Clone, Debug)]
pub struct EnergyWorkspace {
    data: DynamicsData,
    /// [`EnergyWorkspace::push_samples`]'s scratch: the lanes' dynamics and states (joint-major).
    lanes: LaneData,
    lane_q: Vec<LaneValues>,
    lane_qd: Vec<LaneValues>,
    lane_qdd: Vec<LaneValues>,
    lane_tau: Vec<LaneValues>,
    lane_tau_motor: Vec<LaneValues>,
    lane_p_axis: Vec<LaneValues>,
    /// [`EnergyWorkspace::integrate_samples`]' per-axis state after a batch, kept until the batch
    /// is known to be finite.
    batch_next: Vec<AxisState>,
    pub out: SampleOutput,
    prev_t: f64,
    prev_p_total: f64,
    prev_p_axis: Vec<f64>,
    prev_tau_sq: Vec<f64>,
    prev_tm_sq: Vec<f64>,
    start_t: f64,
    energy_axis: Vec<f64>,
    tau_sq_int: Vec<f64>,
    tm_sq_int: Vec<f64>,
    peak_tm: Vec<f64>,
    peak_p: f64,
    count: usize,
    /// Braking energy held in the DC link (J, `Regen::DcLink`), from an empty link.
    dc_link_j: f64,
    /// Bus energy of every sample interval (J), kept under `Regen::DcLink` only: the cycle's
    /// steady-state supply energy needs the whole cycle.
    bus_j: Vec<f64>,
    /// The first failure since [`EnergyWorkspace::reset`]: later samples are ignored.
    failure: Option<Failure>,
}

/// One axis's running integrals, previous-sample values and peak (see [`EnergyWorkspace`]).
#[derive(Clone, Copy, Debug, Default)]
struct AxisState {
    energy: f64,
    tau_sq_int: f64,
    tm_sq_int: f64,
    prev_p: f64,
    prev_tau_sq: f64,
    prev_tm_sq: f64,
    peak_tm: f64,
}

/// What stopped an integration (a [`crate::DynamicsError`] without the non-`Clone` I/O kind).
#[derive(Clone, Debug)]
enum Failure {
    NonFinite(NonFiniteEnergy),
    Shape(String),
}

impl From<&Failure> for crate::DynamicsError {
    fn from(f: &Failure) -> Self {
        match f {
            Failure::NonFinite(e) => crate::DynamicsError::NonFinite(e.clone()),
            Failure::Shape(m) => crate::DynamicsError::Shape(m.clone()),
        }
    }
}

impl EnergyWorkspace {
    pub fn new(model: &DynamicsModel) -> EnergyWorkspace {
        let n = model.dof();
        EnergyWorkspace {
            data: model.new_data(),
            lanes: model.new_lane_data(),
            lane_q: vec![[0.0; LANES]; n],
            lane_qd: vec![[0.0; LANES]; n],
            lane_qdd: vec![[0.0; LANES]; n],
            lane_tau: vec![[0.0; LANES]; n],
            lane_tau_motor: vec![[0.0; LANES]; n],
            lane_p_axis: vec![[0.0; LANES]; n],
            batch_next: vec![AxisState::default(); n],
            out: SampleOutput {
                tau: vec![0.0; n],
                tau_motor: vec![0.0; n],
                p_axis: vec![0.0; n],
                p_total: 0.0,
                energy: 0.0,
            },
            prev_t: 0.0,
            prev_p_total: 0.0,
            prev_p_axis: vec![0.0; n],
            prev_tau_sq: vec![0.0; n],
            prev_tm_sq: vec![0.0; n],
            start_t: 0.0,
            energy_axis: vec![0.0; n],
            tau_sq_int: vec![0.0; n],
            tm_sq_int: vec![0.0; n],
            peak_tm: vec![0.0; n],
            peak_p: f64::NEG_INFINITY,
            count: 0,
            dc_link_j: 0.0,
            bus_j: Vec::new(),
            failure: None,
        }
    }

    /// Starts a new trajectory.
    pub fn reset(&mut self) {
        self.count = 0;
        self.dc_link_j = 0.0;
        self.bus_j.clear();
        self.failure = None;
        self.out.energy = 0.0;
        self.peak_p = f64::NEG_INFINITY;
        for v in [
            &mut self.energy_axis,
            &mut self.tau_sq_int,
            &mut self.tm_sq_int,
            &mut self.peak_tm,
        ] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
    }

    /// Adds one sample at time `t` (increasing); results of this sample are in `self.out`. After
    /// a failure (slices of the wrong length, a non-finite value) samples are ignored until
    /// [`EnergyWorkspace::reset`], and [`EnergyWorkspace::summary`] returns the failure.
    #[inline]
    pub fn push(&mut self, model: &DynamicsModel, power: &PowerModel, t: f64, q: &[f64], qd: &[f64], qdd: &[f64]) {
        if self.failure.is_some() {
            return;
        }
        if let Err(e) = rnea(model, &mut self.data, q, qd, qdd, &mut self.out.tau) {
            self.failure = Some(Failure::Shape(e.to_string()));
            return;
        }
        self.integrate(power, t, qd, qdd);
    }

    /// Pushes samples `0..count` in order, `sample(k)` giving sample `k`'s time, `q`, `qd` and
    /// `qdd`, and calls `each(k, &self.out)` after each: the results of [`Self::push`] sample by
    /// sample, with the inverse dynamics of [`LANES`] samples evaluated at once ([`rnea_lanes`],
    /// whose sines and cosines on the lanes move the last bits: every output within 1e-13 of its
    /// group's scale, tests/batched_energy.rs), and the same first failure. Stops at the first
    /// failure (whose sample `each` does not see).
    pub fn push_samples<'a>(
        &mut self,
        model: &DynamicsModel,
        power: &PowerModel,
        count: usize,
        sample: impl FnMut(usize) -> Sample<'a>,
        each: impl FnMut(usize, &SampleOutput),
    ) {
        self.push_batches::<true>(model, power, count, sample, each);
    }

    /// [`Self::push_samples`] without a look at each sample: the same integrals, peaks, failure
    /// and so the same [`Self::summary`], bit for bit (tests/batched_energy.rs), with `out`
    /// holding the last sample's outputs. The integration of a full batch of [`LANES`] samples
    /// runs on the lanes ([`Self::accumulate_lanes`]) instead of sample by sample: the
    /// trapezoids' terms and the total powers lane by lane, then each running sum takes its terms
    /// in sample order.
    pub fn integrate_samples<'a>(
        &mut self,
        model: &DynamicsModel,
        power: &PowerModel,
        count: usize,
        sample: impl FnMut(usize) -> Sample<'a>,
    ) {
        self.push_batches::<false>(model, power, count, sample, |_, _| {});
    }

    /// [`Self::push_samples`] (`EACH_SAMPLE`) or [`Self::integrate_samples`].
    #[inline(always)]
    fn push_batches<'a, const EACH_SAMPLE: bool>(
        &mut self,
        model: &DynamicsModel,
        power: &PowerModel,
        count: usize,
        mut sample: impl FnMut(usize) -> Sample<'a>,
        mut each: impl FnMut(usize, &SampleOutput),
    ) {
        let n = model.dof();
        let mut start = 0;
        while start < count && self.failure.is_none() {
            let width = LANES.min(count - start);
            let mut batch = [(0.0, &[][..], &[][..], &[][..]); LANES];
            let mut fits = self.lane_tau.len() == n && self.out.tau.len() == n;
            for (l, b) in batch.iter_mut().enumerate().take(width) {
                *b = sample(start + l);
                let (_, q, qd, qdd) = *b;
                fits &= q.len() == n && qd.len() == n && qdd.len() == n;
                if fits {
                    let lanes = [&mut self.lane_q[..], &mut self.lane_qd[..], &mut self.lane_qdd[..]];
                    // Six joints (every bundled robot): a copy with the length known, unrolled.
                    if n == SIX_JOINTS {
                        set_lane::<SIX_JOINTS>(lanes, [q, qd, qdd], l);
                    } else {
                        set_lane::<0>(lanes, [q, qd, qdd], l);
                    }
                }
            }
            // The lanes past `width` keep the values of an earlier batch (finite or not, their
            // torques are not used).
            let lanes_done = fits
                && rnea_lanes(
                    model,
                    &mut self.lanes,
                    &self.lane_q,
                    &self.lane_qd,
                    &self.lane_qdd,
                    &mut self.lane_tau,
                )
                .is_ok();
            let drives_done = lanes_done
                && power.axis_power_lanes(
                    &self.lane_tau,
                    &self.lane_qd,
                    &self.lane_qdd,
                    &mut self.lane_tau_motor,
                    &mut self.lane_p_axis,
                );
            if !EACH_SAMPLE && drives_done && width == LANES {
                let times: LaneValues = std::array::from_fn(|l| batch[l].0);
                if self.accumulate_lanes(power, &times) {
                    start += width;
                    continue;
                }
                // A value that is not finite (or a probe sum that overflowed): sample by sample
                // below, from the state before the batch, finds the failure and its sample.
            }
            for (l, &(t, q, qd, qdd)) in batch.iter().enumerate().take(width) {
                if drives_done {
                    let o = &mut self.out;
                    let lanes = self.lane_tau.iter().zip(&self.lane_tau_motor).zip(&self.lane_p_axis);
                    let outs = o.tau.iter_mut().zip(o.tau_motor.iter_mut()).zip(o.p_axis.iter_mut());
                    for (((tau, tm), p), ((lt, ltm), lp)) in outs.zip(lanes) {
                        (*tau, *tm, *p) = (lt[l], ltm[l], lp[l]);
                    }
                    o.p_total = power.total(&o.p_axis);
                    self.accumulate(power, t);
                } else if lanes_done {
                    for (tau, lane) in self.out.tau.iter_mut().zip(&self.lane_tau) {
                        *tau = lane[l];
                    }
                    self.integrate(power, t, qd, qdd);
                } else {
                    // A slice of the wrong length: the scalar path names it.
                    self.push(model, power, t, q, qd, qdd);
                }
                if self.failure.is_some() {
                    return;
                }
                each(start + l, &self.out);
            }
            start += width;
        }
    }

    /// The rest of [`Self::push`] once `self.out.tau` holds the sample's joint torques: the drive
    /// model, the integrals, the peaks and the check for non-finite values.
    #[inline]
    fn integrate(&mut self, power: &PowerModel, t: f64, qd: &[f64], qdd: &[f64]) {
        let o = &mut self.out;
        o.p_total = power.axis_power(&o.tau, qd, qdd, &mut o.tau_motor, &mut o.p_axis);
        self.accumulate(power, t);
    }

    /// The rest of [`Self::integrate`] once `self.out` holds the sample's torques and powers.
    #[inline]
    fn accumulate(&mut self, power: &PowerModel, t: f64) {
        let o = &mut self.out;
        self.peak_p = self.peak_p.max(o.p_total);
        let n = o.tau.len();
        // The trapezoid's half step; 0 at the first sample, whose integrals stay 0.
        let h = if self.count == 0 {
            self.start_t = t;
            0.0
        } else {
            let h = 0.5 * (t - self.prev_t);
            let bus_j = h * (o.p_total + self.prev_p_total);
            if power.regen == Regen::DcLink {
                self.bus_j.push(bus_j);
            }
            o.energy += power.supply_energy(bus_j, &mut self.dc_link_j);
            h
        };
        let integrate = self.count > 0;
        // The sum of every value this sample checks: finite exactly when all of them are (a NaN or
        // an infinity makes it NaN or infinite), so the per-quantity search runs only on failure.
        // Summed per axis in a tree and then over the axes: one long chain of additions (each
        // waiting for the last) cost more than the rest of this loop.
        let mut probe = o.p_total + o.energy + t;
        let (tau, tau_motor, p_axis) = (&o.tau[..n], &o.tau_motor[..n], &o.p_axis[..n]);
        let (energy_axis, tau_sq_int, tm_sq_int) = (
            &mut self.energy_axis[..n],
            &mut self.tau_sq_int[..n],
            &mut self.tm_sq_int[..n],
        );
        let (prev_p_axis, prev_tau_sq, prev_tm_sq, peak_tm) = (
            &mut self.prev_p_axis[..n],
            &mut self.prev_tau_sq[..n],
            &mut self.prev_tm_sq[..n],
            &mut self.peak_tm[..n],
        );
        for i in 0..n {
            let (tau_sq, tm_sq) = (tau[i] * tau[i], tau_motor[i] * tau_motor[i]);
            if integrate {
                energy_axis[i] += h * (power.axis_share(p_axis[i]) + power.axis_share(prev_p_axis[i]));
                tau_sq_int[i] += h * (tau_sq + prev_tau_sq[i]);
                tm_sq_int[i] += h * (tm_sq + prev_tm_sq[i]);
            }
            prev_p_axis[i] = p_axis[i];
            prev_tau_sq[i] = tau_sq;
            prev_tm_sq[i] = tm_sq;
            peak_tm[i] = peak_tm[i].max(tau_motor[i].abs());
            probe += ((tau[i] + tau_motor[i]) + (p_axis[i] + energy_axis[i])) + (tau_sq_int[i] + tm_sq_int[i]);
        }
        self.prev_t = t;
        self.prev_p_total = o.p_total;
        if !probe.is_finite() {
            self.failure = self.find_non_finite(t).map(Failure::NonFinite);
        }
        self.count += 1;
    }

    /// [`Self::accumulate`] of a full batch of [`LANES`] samples at times `t`, whose joint
    /// torques, motor torques and axis powers are in the lane arrays: `true` with every integral,
    /// peak and `out` as after [`Self::accumulate`] sample by sample (the same operations on
    /// each value, each sum taking its terms in the same order), or `false` with nothing changed
    /// where a checked value may not be finite (the caller then goes sample by sample).
    ///
    /// Whether every sample's values are finite is read off one sum of the batch's inputs and of
    /// the running sums at its end: a running sum that is infinite or NaN after a sample stays so
    /// (adding a finite or infinite term to it never gives a finite value), so it is finite at the
    /// end only if it was at every sample. The sum may also overflow with finite values; then the
    /// sample-by-sample path decides, as it does.
    ///
    /// Compiled for AVX (AVX-512F) where the CPU has it ([`run_lane_kernel`]): the same
    /// operations, the lane loops in wider registers. Measured (callgrind, the 100 mm scan):
    /// 106 -> 67 M instructions.
    fn accumulate_lanes(&mut self, power: &PowerModel, t: &LaneValues) -> bool {
        run_lane_kernel(AccumulateLanes { ws: self, power, t })
    }

    /// The body of [`Self::accumulate_lanes`], inlined into each of its builds.
    #[inline(always)]
    fn accumulate_lanes_here(&mut self, power: &PowerModel, t: &LaneValues) -> bool {
        let n = self.out.tau.len();
        if n == 0
            || self.batch_next.len() != n
            || [self.lane_tau.len(), self.lane_tau_motor.len(), self.lane_p_axis.len()] != [n; 3]
        {
            return false;
        }
        let (tau, tau_motor, p_axis) = (&self.lane_tau[..n], &self.lane_tau_motor[..n], &self.lane_p_axis[..n]);
        let p_total = power.total_lanes(p_axis);
        // The first sample of a trajectory integrates nothing (its half step is 0).
        let first = usize::from(self.count == 0);
        let mut h = [0.0; LANES];
        for l in first..LANES {
            let before = if l == 0 { self.prev_t } else { t[l - 1] };
            h[l] = 0.5 * (t[l] - before);
        }
        let bus_len = self.bus_j.len();
        let (mut energy, mut dc_link_j, mut peak_p) = (self.out.energy, self.dc_link_j, self.peak_p);
        let mut probe = 0.0;
        // Each lane's inputs, summed over the axes and then over the lanes.
        let mut probe_lanes = [0.0; LANES];
        // `power.axis_share`, its test of the policy taken once.
        let clip = power.regen == Regen::None;
        for l in 0..LANES {
            peak_p = peak_p.max(p_total[l]);
            if l >= first {
                let before = if l == 0 { self.prev_p_total } else { p_total[l - 1] };
                let bus_j = h[l] * (p_total[l] + before);
                if power.regen == Regen::DcLink {
                    self.bus_j.push(bus_j);
                }
                energy += power.supply_energy(bus_j, &mut dc_link_j);
            }
            probe += p_total[l] + t[l];
        }
        probe += energy;
        let state = self
            .energy_axis
            .iter()
            .zip(&self.tau_sq_int)
            .zip(&self.tm_sq_int)
            .zip(&self.prev_p_axis)
            .zip(&self.prev_tau_sq)
            .zip(&self.prev_tm_sq)
            .zip(&self.peak_tm);
        let lanes = tau.iter().zip(tau_motor).zip(p_axis);
        for (
            next,
            (((((((energy_axis, tau_sq_int), tm_sq_int), prev_p), prev_tau_sq), prev_tm_sq), peak_tm), ((tau, tm), p)),
        ) in self.batch_next.iter_mut().zip(state.zip(lanes))
        {
            // The terms of the trapezoids, lane by lane (each sample's and its predecessor's: the
            // lanes shifted by one, the state before the batch in the first).
            let (mut tau_sq, mut tm_sq, mut share) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
            for l in 0..LANES {
                tau_sq[l] = tau[l] * tau[l];
                tm_sq[l] = tm[l] * tm[l];
                share[l] = if clip { p[l].max(0.0) } else { p[l] };
                probe_lanes[l] += (tau[l] + tm[l]) + p[l];
            }
            let before = |first: f64, lanes: &LaneValues| -> LaneValues {
                let mut shifted = [first; LANES];
                shifted[1..].copy_from_slice(&lanes[..LANES - 1]);
                shifted
            };
            let share_before = before(power.axis_share(*prev_p), &share);
            let (tau_sq_before, tm_sq_before) = (before(*prev_tau_sq, &tau_sq), before(*prev_tm_sq, &tm_sq));
            let (mut energy_terms, mut tau_terms, mut tm_terms) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
            for l in 0..LANES {
                energy_terms[l] = h[l] * (share[l] + share_before[l]);
                tau_terms[l] = h[l] * (tau_sq[l] + tau_sq_before[l]);
                tm_terms[l] = h[l] * (tm_sq[l] + tm_sq_before[l]);
            }
            // The running sums, in sample order.
            let (mut e, mut ts, mut ms, mut peak) = (*energy_axis, *tau_sq_int, *tm_sq_int, *peak_tm);
            for l in first..LANES {
                e += energy_terms[l];
                ts += tau_terms[l];
                ms += tm_terms[l];
            }
            // `peak.max(|tm|)` of the sample-by-sample path as a compare and select (one
            // instruction instead of `max`'s NaN handling): the same value wherever the batch is
            // kept, since a NaN motor torque fails the probe below, and the values compared are
            // then never NaN nor -0 (absolute values, from a peak that starts at +0).
            for tm in tm {
                let magnitude = tm.abs();
                peak = if magnitude > peak { magnitude } else { peak };
            }
            probe += (e + ts) + ms;
            *next = AxisState {
                energy: e,
                tau_sq_int: ts,
                tm_sq_int: ms,
                prev_p: p[LANES - 1],
                prev_tau_sq: tau_sq[LANES - 1],
                prev_tm_sq: tm_sq[LANES - 1],
                peak_tm: peak,
            };
        }
        probe += probe_lanes.iter().sum::<f64>();
        if !probe.is_finite() {
            self.bus_j.truncate(bus_len);
            return false;
        }
        let state = self
            .energy_axis
            .iter_mut()
            .zip(self.tau_sq_int.iter_mut())
            .zip(self.tm_sq_int.iter_mut())
            .zip(self.prev_p_axis.iter_mut())
            .zip(self.prev_tau_sq.iter_mut())
            .zip(self.prev_tm_sq.iter_mut())
            .zip(self.peak_tm.iter_mut());
        for (next, ((((((energy_axis, tau_sq_int), tm_sq_int), prev_p), prev_tau_sq), prev_tm_sq), peak_tm)) in
            self.batch_next.iter().zip(state)
        {
            (*energy_axis, *tau_sq_int, *tm_sq_int) = (next.energy, next.tau_sq_int, next.tm_sq_int);
            (*prev_p, *prev_tau_sq, *prev_tm_sq, *peak_tm) =
                (next.prev_p, next.prev_tau_sq, next.prev_tm_sq, next.peak_tm);
        }
        if first == 1 {
            self.start_t = t[0];
        }
        let o = &mut self.out;
        for (((tau_out, tm_out), p_out), ((tau, tm), p)) in o
            .tau
            .iter_mut()
            .zip(o.tau_motor.iter_mut())
            .zip(o.p_axis.iter_mut())
            .zip(tau.iter().zip(tau_motor).zip(p_axis))
        {
            (*tau_out, *tm_out, *p_out) = (tau[LANES - 1], tm[LANES - 1], p[LANES - 1]);
        }
        (o.p_total, o.energy) = (p_total[LANES - 1], energy);
        (self.dc_link_j, self.peak_p) = (dc_link_j, peak_p);
        (self.prev_t, self.prev_p_total) = (t[LANES - 1], p_total[LANES - 1]);
        self.count += LANES;
        true
    }

    /// The first non-finite output of the current sample (`self.count` is its index).
    fn find_non_finite(&self, t: f64) -> Option<NonFiniteEnergy> {
        let o = &self.out;
        let at = |quantity, axis, value| NonFiniteEnergy {
            sample: self.count,
            t_s: t,
            quantity,
            axis,
            value,
        };
        let per_axis = [
            (EnergyQuantity::JointTorque, &o.tau),
            (EnergyQuantity::MotorTorque, &o.tau_motor),
            (EnergyQuantity::AxisPower, &o.p_axis),
            (EnergyQuantity::Energy, &self.energy_axis),
            (EnergyQuantity::TorqueSquareIntegral, &self.tau_sq_int),
            (EnergyQuantity::TorqueSquareIntegral, &self.tm_sq_int),
        ];
        for (quantity, values) in per_axis {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Some(at(quantity, Some(i), values[i]));
            }
        }
        if !o.p_total.is_finite() {
            return Some(at(EnergyQuantity::TotalPower, None, o.p_total));
        }
        if !(o.energy.is_finite() && t.is_finite()) {
            return Some(at(EnergyQuantity::Energy, None, o.energy));
        }
        None
    }

    /// The first failure since the last [`EnergyWorkspace::reset`], if any.
    pub fn failure(&self) -> Option<crate::DynamicsError> {
        self.failure.as_ref().map(Into::into)
    }

    /// Total energy so far (J) without building a summary. Under `Regen::DcLink`, that of the
    /// cyclic steady state of the samples so far (the link starts with what it holds at the end,
    /// [`crate::DcLinkCycle`]); the running `out.energy` of each sample starts from an empty link.
    #[inline]
    pub fn energy_j(&self, power: &PowerModel) -> f64 {
        if power.regen == Regen::DcLink {
            power.cycle_supply_energy(self.bus_j.iter().copied())
        } else {
            self.out.energy
        }
    }

    /// Per-axis energy so far (J).
    pub fn energy_axis_j(&self) -> &[f64] {
        &self.energy_axis
    }

    /// Peak total power so far (W).
    pub fn peak_power_w(&self) -> f64 {
        self.peak_p
    }

    /// Duration from the first to the last pushed sample (s).
    pub fn duration_s(&self) -> f64 {
        if self.count > 0 {
            self.prev_t - self.start_t
        } else {
            0.0
        }
    }

    /// The summary of the samples pushed since the last reset, or the first failure met on the
    /// way ([`crate::DynamicsError::NonFinite`], [`crate::DynamicsError::Shape`]): never a
    /// summary with NaN or infinity in it.
    pub fn summary(&self, power: &PowerModel) -> Result<EnergySummary, crate::DynamicsError> {
        if let Some(f) = &self.failure {
            return Err(f.into());
        }
        let d = self.duration_s();
        let rms = |v: &[f64]| {
            v.iter()
                .map(|x| if d > 0.0 { (x / d).sqrt() } else { 0.0 })
                .collect::<Vec<_>>()
        };
        let summary = EnergySummary {
            energy_j: self.energy_j(power),
            energy_axis_j: self.energy_axis.clone(),
            duration_s: d,
            peak_power_w: if self.count > 0 { self.peak_p } else { 0.0 },
            mean_power_w: if d > 0.0 { self.energy_j(power) / d } else { 0.0 },
            rms_torque_nm: rms(&self.tau_sq_int),
            peak_motor_torque_nm: self.peak_tm.clone(),
            rms_motor_torque_nm: rms(&self.tm_sq_int),
            standby_energy_j: power.standby_power_w * d,
            samples: self.count,
        };
        // Each sample's values were finite; what is derived from them (means, RMS, standby
        // energy) can still overflow.
        let last = |quantity, axis: Option<usize>, value| NonFiniteEnergy {
            sample: self.count.saturating_sub(1),
            t_s: self.prev_t,
            quantity,
            axis,
            value,
        };
        let derived = [
            (EnergyQuantity::TorqueSquareIntegral, &summary.rms_torque_nm),
            (EnergyQuantity::TorqueSquareIntegral, &summary.rms_motor_torque_nm),
        ];
        for (quantity, values) in derived {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(last(quantity, Some(i), values[i]).into());
            }
        }
        for v in [summary.peak_power_w, summary.mean_power_w, summary.standby_energy_j] {
            if !v.is_finite() {
                return Err(last(EnergyQuantity::TotalPower, None, v).into());
            }
        }
        Ok(summary)
    }
}

/// [`EnergyWorkspace::accumulate_lanes`] as a [`LaneKernel`].
struct AccumulateLanes<'a> {
    ws: &'a mut EnergyWorkspace,
    power: &'a PowerModel,
    t: &'a LaneValues,
}

impl LaneKernel for AccumulateLanes<'_> {
    type Output = bool;
    #[inline(always)]
    fn run(self) -> bool {
        self.ws.accumulate_lanes_here(self.power, self.t)
    }
}

/// Energy of a whole trajectory; `each` sees every sample's outputs until the first non-finite
/// one, which ends the integration with [`crate::DynamicsError::NonFinite`]. To write the time
/// series, use [`crate::export::write_energy_csv`] (it streams).
pub fn trajectory_energy(
    model: &DynamicsModel,
    power: &PowerModel,
    traj: &JointTrajectory,
    mut each: impl FnMut(usize, &SampleOutput),
) -> Result<EnergySummary, crate::DynamicsError> {
    traj.check_shape(model.dof())?;
    let mut ws = EnergyWorkspace::new(model);
    ws.push_samples(
        model,
        power,
        traj.len(),
        |k| {
            let (q, qd, qdd) = traj.sample(k);
            (traj.t[k], q, qd, qdd)
        },
        &mut each,
    );
    ws.summary(power)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ps_model::math::ulps;
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    #[test]
    fn six_columns_differentiate_as_each_column_alone_bit_for_bit() {
        // The six-column loop is its own copy: each of its columns against the one-column loop.
        let mut rng = SmallRng::seed_from_u64(6);
        let mut x = vec![0.0];
        for _ in 1..300 {
            x.push(x.last().unwrap() + rng.random_range(0.001..0.005));
        }
        let n = x.len();
        for d in [SIX_JOINTS, 5, 7] {
            let y: Vec<f64> = (0..n * d).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (mut d1, mut d2) = (vec![0.0; n * d], vec![0.0; n * d]);
            central_differences(&x, &y, d, &mut d1, &mut d2);
            for i in 0..d {
                let column: Vec<f64> = (0..n).map(|k| y[k * d + i]).collect();
                let (mut c1, mut c2) = (vec![0.0; n], vec![0.0; n]);
                central_differences(&x, &column, 1, &mut c1, &mut c2);
                for k in 0..n {
                    assert_eq!(
                        d1[k * d + i].to_bits(),
                        c1[k].to_bits(),
                        "d1 column {i} of {d}, row {k}"
                    );
                    assert_eq!(
                        d2[k * d + i].to_bits(),
                        c2[k].to_bits(),
                        "d2 column {i} of {d}, row {k}"
                    );
                }
            }
        }
    }
    /// [`central_differences`]' interior in the build it dispatches to (AVX where the CPU has
    /// it) gives the bits of the baseline-instruction build, for six columns and others.
    #[test]
    fn the_dispatched_differences_give_the_baseline_bits() {
        let mut rng = SmallRng::seed_from_u64(9);
        for round in 0..200 {
            let n = rng.random_range(3..400);
            let mut x = vec![0.0];
            for _ in 1..n {
                x.push(x.last().unwrap() + rng.random_range(1e-4..5e-3));
            }
            let d = [SIX_JOINTS, 1, 5, 7][round % 4];
            let y: Vec<f64> = (0..n * d).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (mut d1, mut d2) = (vec![0.0; n * d], vec![0.0; n * d]);
            central_differences(&x, &y, d, &mut d1, &mut d2);
            let (mut b1, mut b2) = (vec![0.0; n * d], vec![0.0; n * d]);
            InteriorDifferences {
                x: &x,
                y: &y,
                d,
                d1: &mut b1,
                d2: &mut b2,
            }
            .run();
            let bits = |v: &[f64]| v[d..(n - 1) * d].iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
            assert_eq!(bits(&d1), bits(&b1), "d1, {n} rows of {d}");
            assert_eq!(bits(&d2), bits(&b2), "d2, {n} rows of {d}");
        }
    }

    /// Every piece of an [`EnergyWorkspace`]'s integration state, as bits.
    fn state_bits(ws: &EnergyWorkspace) -> Vec<u64> {
        let o = &ws.out;
        let vectors = [
            &o.tau,
            &o.tau_motor,
            &o.p_axis,
            &ws.prev_p_axis,
            &ws.prev_tau_sq,
            &ws.prev_tm_sq,
            &ws.energy_axis,
            &ws.tau_sq_int,
            &ws.tm_sq_int,
            &ws.peak_tm,
            &ws.bus_j,
        ];
        let scalars = [
            o.p_total,
            o.energy,
            ws.prev_t,
            ws.prev_p_total,
            ws.start_t,
            ws.peak_p,
            ws.dc_link_j,
        ];
        let mut bits: Vec<u64> = vectors
            .iter()
            .flat_map(|v| v.iter())
            .chain(&scalars)
            .map(|x| x.to_bits())
            .collect();
        bits.push(ws.count as u64);
        bits
    }

    /// [`EnergyWorkspace::accumulate_lanes`] in the build it dispatches to (AVX where the CPU has
    /// it) leaves the state of the baseline-instruction build, bit for bit, and the same answer,
    /// under every policy, at the first batch and later ones, with zeros, signed zeros, equal
    /// motor torques and non-finite values among the lanes.
    #[test]
    fn the_dispatched_lane_integration_gives_the_baseline_bits() {
        let robot = ps_model::load_urdf(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf"),
            &ps_model::UrdfOptions::default(),
        )
        .unwrap();
        let model = DynamicsModel::new(&robot, None);
        let mut rng = SmallRng::seed_from_u64(71);
        for regen in [Regen::DcBus, Regen::None, Regen::Full, Regen::DcLink] {
            let power = PowerModel::new(None, regen);
            let mut ws = EnergyWorkspace::new(&model);
            let mut time = 0.0;
            for round in 0..400 {
                let value = |rng: &mut SmallRng| match rng.random_range(0..40) {
                    0 => 0.0,
                    1 => -0.0,
                    2 => 7.5,
                    3 if round % 11 == 0 => f64::NAN,
                    4 if round % 13 == 0 => f64::INFINITY,
                    _ => rng.random_range(-300.0..300.0),
                };
                for lanes in [&mut ws.lane_tau, &mut ws.lane_tau_motor, &mut ws.lane_p_axis] {
                    for lane in lanes.iter_mut() {
                        lane.iter_mut().for_each(|x| *x = value(&mut rng));
                    }
                }
                let t: LaneValues = std::array::from_fn(|l| time + 0.004 * (l + 1) as f64);
                let mut baseline = ws.clone();
                let kept = ws.accumulate_lanes(&power, &t);
                let baseline_kept = AccumulateLanes {
                    ws: &mut baseline,
                    power: &power,
                    t: &t,
                }
                .run();
                assert_eq!(kept, baseline_kept, "{regen}, round {round}");
                assert_eq!(state_bits(&ws), state_bits(&baseline), "{regen}, round {round}");
                if kept {
                    time = t[LANES - 1];
                }
                if round % 50 == 49 {
                    ws.reset();
                }
            }
        }
    }

    /// The interior rows by division, as before the per-row reciprocals: the reference.
    fn interior_by_division(x: &[f64], y: &[f64], d: usize, k: usize, i: usize) -> (f64, f64, f64) {
        let (a, b, c) = (y[(k - 1) * d + i], y[k * d + i], y[(k + 1) * d + i]);
        let (hm, hp) = (x[k] - x[k - 1], x[k + 1] - x[k]);
        let h = hm + hp;
        let (sm, sp) = ((b - a) / hm, (c - b) / hp);
        ((sm * hp + sp * hm) / h, 2.0 * (sp - sm) / h, sm.abs().max(sp.abs()))
    }

    #[test]
    fn per_row_reciprocals_stay_within_the_bound_of_the_quotients() {
        // Random and uniform (k * 4 ms, the scan's samples) grids, random values and a smooth
        // joint motion (whose second differences cancel most).
        let mut rng = SmallRng::seed_from_u64(14);
        let n = 2_000;
        let mut random_grid = vec![0.0];
        for _ in 1..n {
            random_grid.push(random_grid.last().unwrap() + rng.random_range(1e-4..5e-3));
        }
        let uniform_grid: Vec<f64> = (0..n).map(|k| k as f64 * 0.004).collect();
        let mut worst = (0.0f64, 0.0f64);
        let mut moved = 0;
        for x in [&random_grid, &uniform_grid] {
            for d in [SIX_JOINTS, 1, 7] {
                let noise: Vec<f64> = (0..n * d).map(|_| rng.random_range(-3.0..3.0)).collect();
                let smooth: Vec<f64> = (0..n * d)
                    .map(|v| (x[v / d] * (1.0 + (v % d) as f64)).sin() * 2.5 + 0.1 * (v % d) as f64)
                    .collect();
                for y in [&noise, &smooth] {
                    let (mut d1, mut d2) = (vec![0.0; n * d], vec![0.0; n * d]);
                    central_differences(x, y, d, &mut d1, &mut d2);
                    for k in 1..n - 1 {
                        let h = x[k + 1] - x[k - 1];
                        for i in 0..d {
                            let (r1, r2, slope) = interior_by_division(x, y, d, k, i);
                            let (e1, e2) = ((d1[k * d + i] - r1).abs(), (d2[k * d + i] - r2).abs());
                            let (u1, u2) = (f64::EPSILON * slope, f64::EPSILON * slope * 2.0 / h);
                            assert!(e1 <= DIFFERENCE_ROUNDING_BOUND * u1, "d1 row {k} col {i}: {e1:e}");
                            assert!(e2 <= DIFFERENCE_ROUNDING_BOUND * u2, "d2 row {k} col {i}: {e2:e}");
                            worst = (worst.0.max(e1 / u1), worst.1.max(e2 / u2));
                            moved += usize::from(ulps(d1[k * d + i], r1) + ulps(d2[k * d + i], r2) > 0);
                        }
                    }
                }
            }
        }
        // The bound is not slack beyond reason, and the reciprocals do move bits (the reference is
        // not the code under test).
        assert!(worst.0 > 0.5 && worst.1 > 0.5, "worst {worst:?}");
        assert!(moved > 0);
    }
}
