//! Jerk limiting of a path-speed profile in the phase plane, by passes that only ever lower it.
//!
//! The profile is `x_j = ṡ²` at the nodes `s_j` of one stop-to-stop stretch (`x = 0` at both
//! ends), with constant path acceleration `a_j = (x_{j+1} - x_j) / (2 h_j)` on segment `j`
//! (`h_j = s_{j+1} - s_j`), which lasts `τ_j = 2 h_j / (√x_j + √x_{j+1})`. The path jerk at node
//! `j` is the change of acceleration over the time between the segment midpoints,
//! `(a_j - a_{j-1}) / T_j` with `T_j = (τ_{j-1} + τ_j) / 2`; the TCP is at rest (`a = 0`)
//! before and after the stretch. Limiting `|a_j - a_{j-1}| <= J T_j` is a bound on the change of
//! acceleration per node; sampled at the controller period it is a bound on `d³s/dt³`.
//!
//! Three passes, each lowering `x` only, so that every speed limit of the profile stays met:
//! - [`forward_sweep`]: the acceleration may rise by at most `J T_j` per node, starting from
//!   (at most) half a step above zero where it was negative. Limits rises of acceleration by
//!   lowering the profile after them (the TCP leaves a dip or a stop with an S-curve).
//! - [`backward_sweep`]: the same in reverse for decelerations (the TCP enters a dip or a stop
//!   with an S-curve), within the deceleration bound `lo` of the caller (the joint acceleration
//!   and motor torque limits), so the earlier braking this needs stays feasible.
//! - [`concave_pass`]: drops of acceleration (accelerating into cruise, cruise into braking): the
//!   largest profile below `x` whose acceleration falls by at most `J T_j` per node is unique, the
//!   lower convex hull of `x + Φ` less `Φ`, where `Φ` has its slope rising by `J T_j` per node;
//!   the hull never raises a rise of acceleration, so the first two passes stay satisfied.
//!
//! After the forward and backward sweeps every rise of acceleration is within `J T_j`; the
//! concave pass keeps that and bounds every drop. `T_j` is taken from the profile before each
//! pass; lowering `x` only lengthens the segments, so the bound holds for the final profile too.
//! The sweeps solve for the segment time they create (bisection), so ramps are not made slower
//! than the bound needs.

/// Bisection steps of the sweeps' solve for the acceleration that meets the jerk bound with the
/// segment time it creates, counted from a bracket as wide as the node's acceleration step: the
/// ramp ends at most 1/256 (0.4 %) of that step below the bound ([`sweep_bisections`] adds the
/// steps a wider bracket needs).
const SWEEP_BISECTIONS: usize = 8;

/// Reusable buffers of [`concave_pass`] (no allocation once warm).
#[derive(Clone, Debug, Default)]
pub struct JerkBuffers {
    phi: Vec<f64>,
    /// `x + Φ` at every node (the points whose hull the pass takes).
    lifted: Vec<f64>,
    /// `√max(x, 0)` at every node and the segment times from them: in their own loops, which
    /// run two lanes per instruction, before the serial sum of `Φ`.
    roots: Vec<f64>,
    taus: Vec<f64>,
    hull: Vec<HullVertex>,
}

/// A vertex of [`below_lower_hull`]'s hull: node `index` with its `s` and `x + Φ`, kept with
/// the index so that the hull's tests read them without a lookup per vertex.
#[derive(Clone, Copy, Debug)]
struct HullVertex {
    index: usize,
    s: f64,
    lifted: f64,
}

/// Duration of a segment of length `h` between `x0` and `x1` (infinite when both are zero).
#[inline]
fn segment_time(h: f64, x0: f64, x1: f64) -> f64 {
    segment_time_from_roots(h, x0.max(0.0).sqrt(), x1.max(0.0).sqrt())
}

/// [`segment_time`] with one end's `√max(x, 0)` already known (the sweeps' bisections move only
/// the other end): the same sum of the two roots, so the same value bit for bit.
#[inline]
fn segment_time_with_root(h: f64, root_fixed: f64, x_moving: f64) -> f64 {
    segment_time_from_roots(h, root_fixed, x_moving.max(0.0).sqrt())
}

/// [`segment_time`] from both ends' `√max(x, 0)`: the same sum, so the same value bit for bit
/// (floating-point addition is commutative).
#[inline]
fn segment_time_from_roots(h: f64, root_a: f64, root_b: f64) -> f64 {
    let v = root_a + root_b;
    if v > 0.0 {
        2.0 * h / v
    } else {
        f64::INFINITY
    }
}

/// `steps` halvings of the bracket from `ok` (where `keeps` holds) to `bad` (where it does not),
/// keeping the side where `keeps(mid)` holds; returns the final `ok`. Three levels per step (then
/// two, then one): the midpoint, the two midpoints that can follow it and the four after those
/// are known before any test, so the square roots and divisions of their seven tests overlap
/// instead of waiting for each other (the sweeps' cost was this chain of latencies; the sweeps
/// are a quarter faster). The same midpoints, tested the same way, as halving one level at a
/// time: the same result bit for bit.
#[inline]
fn bisect(ok: f64, bad: f64, steps: usize, keeps: impl Fn(f64) -> bool) -> f64 {
    bisect_bracket(ok, bad, steps, keeps).0
}

/// [`bisect`], returning the final bracket (`ok`, `bad`).
#[inline(always)]
fn bisect_bracket(mut ok: f64, mut bad: f64, steps: usize, keeps: impl Fn(f64) -> bool) -> (f64, f64) {
    let mut left = steps;
    while left >= 3 {
        // Level 1 at `m`; level 2 at `a` (m kept: ok = m) or `b` (not: bad = m); level 3 at
        // `aa` / `ab` after `a` kept / not, `ba` / `bb` after `b` kept / not.
        let m = 0.5 * (ok + bad);
        let (a, b) = (0.5 * (m + bad), 0.5 * (ok + m));
        let (aa, ab) = (0.5 * (a + bad), 0.5 * (m + a));
        let (ba, bb) = (0.5 * (b + m), 0.5 * (ok + b));
        let t = [keeps(m), keeps(a), keeps(b), keeps(aa), keeps(ab), keeps(ba), keeps(bb)];
        // The bracket after level 1, level 2's point and test, and level 3's points and tests.
        let (ok1, bad1, p2, t2, p3_kept, t3_kept, p3_not, t3_not) = if t[0] {
            (m, bad, a, t[1], aa, t[3], ab, t[4])
        } else {
            (ok, m, b, t[2], ba, t[5], bb, t[6])
        };
        let (ok2, bad2, p3, t3) = if t2 {
            (p2, bad1, p3_kept, t3_kept)
        } else {
            (ok1, p2, p3_not, t3_not)
        };
        (ok, bad) = if t3 { (p3, bad2) } else { (ok2, p3) };
        left -= 3;
    }
    while left >= 2 {
        let mid = 0.5 * (ok + bad);
        // The next midpoint when `mid` is kept (ok = mid), and when it is not (bad = mid).
        let (after_kept, after_not) = (0.5 * (mid + bad), 0.5 * (ok + mid));
        let (kept, kept_next, not_next) = (keeps(mid), keeps(after_kept), keeps(after_not));
        if kept {
            ok = mid;
            if kept_next {
                ok = after_kept;
            } else {
                bad = after_kept;
            }
        } else {
            bad = mid;
            if not_next {
                ok = after_not;
            } else {
                bad = after_not;
            }
        }
        left -= 2;
    }
    if left == 1 {
        let mid = 0.5 * (ok + bad);
        if keeps(mid) {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    (ok, bad)
}

/// Most arithmetic halvings of a sweep's bracket ([`sweep_bisections`]): past 52 an `f64`
/// bracket cannot shrink further relative to its ends.
const MAX_SWEEP_BISECTIONS: usize = 52;

/// Halvings that shrink a bracket of `width` to `1/2^SWEEP_BISECTIONS` of the acceleration
/// step `step` the jerk bound allows at the node: a tolerance relative to the step, not to the
/// acceleration, so that a ramp of many small steps does not lose a fraction of its
/// acceleration at each node (which would grow with the node count).
///
/// `⌈log2(width / step)⌉` comes from the ratio's exponent bits where that is libm's answer
/// too (libm's `log2` was 1 % of the scan's CPU time); ratios within [`LOG2_GUARD_ULPS`] of a
/// power of two, and ratios that are not normal numbers above 1, take the libm code
/// ([`sweep_bisections_libm`]), so the count is the same in every case (tested).
#[inline]
fn sweep_bisections(width: f64, step: f64) -> usize {
    let ratio = width / step;
    if ratio > 1.0 && ratio.is_normal() {
        let bits = ratio.to_bits();
        let mantissa = bits & MANTISSA_MASK;
        if mantissa >= LOG2_GUARD_ULPS {
            // ratio = (1 + f) 2^e with f >= 2^-40: log2 lies in (e, e + 1], at least 1e-12 above e
            // (far beyond libm's rounding there), so its ceiling is e + 1.
            let exponent = (bits >> F64_MANTISSA_BITS) as usize - F64_EXPONENT_BIAS;
            return (SWEEP_BISECTIONS + exponent + 1).min(MAX_SWEEP_BISECTIONS);
        }
    }
    sweep_bisections_libm(width, step)
}

/// Mantissa bits of an `f64`, their mask, and the exponent bias (IEEE 754 binary64).
const F64_MANTISSA_BITS: u32 = 52;
const MANTISSA_MASK: u64 = (1 << F64_MANTISSA_BITS) - 1;
const F64_EXPONENT_BIAS: usize = 1023;

/// Ratios whose mantissa is below this many ulps above a power of two `2^e` (a fraction of
/// 2^-40) go to libm: there `log2` may round onto `e` itself.
const LOG2_GUARD_ULPS: u64 = 1 << 12;

/// [`sweep_bisections`] by libm's `log2` (the code its fast path replaces, and its fallback).
#[inline(never)]
fn sweep_bisections_libm(width: f64, step: f64) -> usize {
    let extra = (width / step).log2().ceil();
    if extra > 0.0 {
        (SWEEP_BISECTIONS + extra as usize).min(MAX_SWEEP_BISECTIONS)
    } else {
        SWEEP_BISECTIONS
    }
}

/// Most geometric halvings of [`within_factor_two`]: enough for any bracket of finite `f64`s.
const GEOMETRIC_HALVINGS: usize = 64;

/// Narrows a bracket from `ok` (where `keeps` holds) to `bad` (where it does not), both of one
/// sign, until `bad` is within twice `ok`, by halving its ratio at the geometric midpoint; the
/// arithmetic [`bisect`] after it then resolves the bound to `1/2^steps` of itself. Near a stop
/// the sweeps' bracket spans orders of magnitude (the unlimited acceleration of the first
/// nodes against the jerk-limited one): arithmetic halvings alone would stop far above the
/// bound and keep its lower end, a start from rest hundreds of times too slow.
#[inline]
fn within_factor_two(mut ok: f64, mut bad: f64, keeps: impl Fn(f64) -> bool) -> (f64, f64) {
    for _ in 0..GEOMETRIC_HALVINGS {
        if !(ok * bad > 0.0 && bad.abs() > 2.0 * ok.abs()) {
            break;
        }
        let mid = ok.signum() * (ok * bad).sqrt();
        if keeps(mid) {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    (ok, bad)
}

/// Newton steps of [`flip_estimate`] at most (it stops once a step is below [`NEWTON_TOLERANCE`]
/// of the root; from its starting bound that takes a handful).
const NEWTON_STEPS: usize = 64;

/// Relative size of the last Newton step at which [`flip_estimate`] stops. The cubic's error
/// after a step `δ` is at most `(3 u + r) δ² / (4 u²)` (`F'' = 6 u + 2 r`, `F' >= 2 u²`, `r = √x`),
/// so below `2^-40 max(u, r)` here: in the acceleration (`Δa ≈ u Δu / h`, `u² <= x + 2 h |a|`)
/// within `2^-39` of the test's scale, far inside the probes' `2^-32` of it.
const NEWTON_TOLERANCE: f64 = 1.0 / (1u64 << 20) as f64;

/// Half-width of the probes around [`flip_estimate`]'s root, relative to the scale of the
/// terms of the sweep's test (`|a| + |a_prev| + |x|/h`): wide against the estimate's rounding
/// (a few ulps of those terms, below `2^-45` of them) and against how far the test's own
/// roundings move its flip, narrow against the bisection's last bracket (1/256 of the node's
/// acceleration step), so that almost no midpoint falls between the probes.
const PROBE_HALF_WIDTH: f64 = 1.0 / (1u64 << 32) as f64;

/// The acceleration `a` at which a sweep's test `a <= max(a_prev + J t(a), J t(a) / 2)` flips,
/// with `t(a) = (τ_prev + 2 h / (√x + √(x + 2 h a))) / 2` (the forward sweep as written; the
/// backward sweep is the same with `-a`), and a half-width for probes around it; `None` when it
/// is not finite. An estimate only: [`solve_sweep`] checks the test on both probes before it
/// trusts them, so its result never depends on this being right.
///
/// With `u = √(x + 2 h a)` each branch `a = C + J' h / (√x + u)` (`C = a_prev + J τ_prev / 2`,
/// `J' = J`; or `C = J τ_prev / 4`, `J' = J / 2`) is the cubic `(u + √x)(u² - D) = K`, `D = x + 2
/// h C`, `K = 2 J' h²`, increasing and convex for `u > √max(D, 0)`; Newton's method from an
/// upper bound of its root descends to it. The test's right side is the larger branch, so its
/// flip is the larger of the two roots (the second only matters when `a_prev < 0`).
#[inline]
fn flip_estimate(h: f64, x: f64, root: f64, prev_acc: f64, prev_tau: f64, jerk: f64) -> Option<(f64, f64)> {
    let branch = |c: f64, j: f64| {
        let d = x + 2.0 * h * c;
        let k = 2.0 * j * h * h;
        let s = d.max(0.0).sqrt();
        // Upper bounds of the root: at u = s + k / (2 s (s + √x)) and at u = s + ∛k the cubic's
        // left side is at least k (the cube root only where the first is poor, near a stop).
        let mut step = k / (2.0 * s * (s + root));
        if step > s || step.is_nan() {
            step = step.min(k.cbrt());
        }
        let mut u = s + step;
        for _ in 0..NEWTON_STEPS {
            let e = u * u - d;
            let du = ((u + root) * e - k) / (e + 2.0 * u * (u + root));
            u -= du;
            // Stops on a step that is small, negative (rounding at the root) or NaN.
            let descending = du > u * NEWTON_TOLERANCE;
            if !descending {
                break;
            }
        }
        (u * u - x) / (2.0 * h)
    };
    let mut a = branch(prev_acc + 0.5 * jerk * prev_tau, jerk);
    if prev_acc < 0.0 {
        a = a.max(branch(0.25 * jerk * prev_tau, 0.5 * jerk));
    }
    let half_width = (a.abs() + prev_acc.abs() + x.abs() / h) * PROBE_HALF_WIDTH;
    (a.is_finite() && half_width.is_finite()).then_some((a, half_width))
}

/// Magnitudes of a bracket's ends (m/s²) that [`solve_sweep`] decides by its probes: between
/// `1/PROBE_RANGE` and `PROBE_RANGE`.
const PROBE_RANGE: f64 = 1e100;

/// The sweeps' solve for the bound: [`within_factor_two`], then [`bisect`] for `steps(ok, bad)`
/// halvings, from `ok` (where `keeps` holds) to `bad`. `keeps` must be monotone: true on `ok`'s
/// side of one point, false beyond it (the sweeps' tests are: every rounding in them is
/// monotone). `probes` = (`ok_probe`, `bad_probe`) around where `keeps` flips: when `keeps` holds
/// at `ok_probe` and not at `bad_probe`, the solve runs with the test "on `ok_probe`'s side of
/// it", which agrees with `keeps` (monotone) at every midpoint outside the two probes, without
/// its square root and division. A midpoint between them would become the bracket's `bad` end
/// (the test fails there) and the bracket never grows again (a midpoint of `ok` and `bad` is
/// not beyond `bad` after rounding), so a final `bad` end not beyond `bad_probe` is the only sign
/// of one: then the solve is repeated with `keeps` throughout. The result is that of `keeps`
/// alone, bit for bit (tested).
#[inline(always)]
fn solve_sweep(
    ok: f64,
    bad: f64,
    keeps: impl Fn(f64) -> bool,
    steps: impl Fn(f64, f64) -> usize,
    probes: Option<(f64, f64)>,
) -> f64 {
    // Within this range the brackets' products and square roots neither overflow nor
    // underflow (where a geometric midpoint could round beyond `bad`).
    let moderate = |v: f64| v.abs() > PROBE_RANGE.recip() && v.abs() < PROBE_RANGE;
    if let Some((ok_probe, bad_probe)) = probes {
        if moderate(ok) && moderate(bad) && keeps(ok_probe) && !keeps(bad_probe) {
            let (result, bad_end) = if ok_probe < bad_probe {
                let (ok, bad) = within_factor_two(ok, bad, |mid| mid <= ok_probe);
                bisect_bracket(ok, bad, steps(ok, bad), |mid| mid <= ok_probe)
            } else {
                let (ok, bad) = within_factor_two(ok, bad, |mid| mid >= ok_probe);
                bisect_bracket(ok, bad, steps(ok, bad), |mid| mid >= ok_probe)
            };
            let clear = if ok_probe < bad_probe {
                bad_end >= bad_probe
            } else {
                bad_end <= bad_probe
            };
            if clear {
                return result;
            }
        }
    }
    let (ok, bad) = within_factor_two(ok, bad, &keeps);
    bisect(ok, bad, steps(ok, bad), &keeps)
}

/// [`flip_estimate`] where the sweeps may use it (`predict`, and a positive finite jerk limit,
/// under which their tests are monotone: with a jerk of 0 or infinity `J t` can be NaN).
#[inline(always)]
fn predict_probes(predict: bool, jerk: f64, estimate: impl FnOnce() -> Option<(f64, f64)>) -> Option<(f64, f64)> {
    if predict && jerk > 0.0 && jerk.is_finite() {
        estimate()
    } else {
        None
    }
}

/// Limits rises of acceleration to `jerk` (see the module doc) by lowering `x` after them.
pub fn forward_sweep(s: &[f64], x: &mut [f64], jerk: f64) {
    forward_sweep_with(s, x, jerk, true, true);
}

/// [`forward_sweep`]; `shortcut` false evaluates the bound at every node, `predict` false solves
/// without [`flip_estimate`]'s probes (the code each replaced, kept for the tests that both give
/// the same bits).
#[inline(always)]
fn forward_sweep_with(s: &[f64], x: &mut [f64], jerk: f64, shortcut: bool, predict: bool) {
    let n = x.len();
    if n < 2 {
        return;
    }
    let mut prev_acc = 0.0;
    let mut prev_tau = 0.0;
    // `√max(x_j, 0)` carried from the previous segment's end (x_j is final once passed).
    let mut carried_root: Option<f64> = None;
    for j in 0..n - 1 {
        let h = s[j + 1] - s[j];
        if h <= 0.0 {
            carried_root = None;
            continue;
        }
        let x0 = x[j];
        let root0 = carried_root.unwrap_or_else(|| x0.max(0.0).sqrt());
        // The largest acceleration allowed after `prev_acc` when the segment ends at x0 + 2 h a.
        let bound = |acc: f64| {
            let t = 0.5 * (prev_tau + segment_time_with_root(h, root0, x0 + 2.0 * h * acc));
            f64::max(prev_acc + jerk * t, 0.5 * jerk * t)
        };
        let current = (x[j + 1] - x0) / (2.0 * h);
        let mut acc = current;
        // `bound` rises with the segment time, which is at least 0: `floor`, the same operations
        // on the time 0 (each rounding is monotone), is at most `bound(acc)` for every `acc`,
        // so an acceleration within it stands without the root and division of `bound`.
        let half_prev = 0.5 * prev_tau;
        let floor = f64::max(prev_acc + jerk * half_prev, 0.5 * jerk * half_prev);
        let b0 = if shortcut && current <= floor {
            floor
        } else {
            bound(current)
        };
        if current > b0 {
            // bound() falls as acc grows (shorter segment): b0 meets it, `current` does not.
            let keeps = |mid: f64| mid <= bound(mid);
            let probes = predict_probes(predict, jerk, || flip_estimate(h, x0, root0, prev_acc, prev_tau, jerk))
                .map(|(a, w)| (a - w, a + w));
            let steps = |ok: f64, bad: f64| sweep_bisections(bad - ok, ok - prev_acc);
            acc = solve_sweep(b0, current, keeps, steps, probes);
            x[j + 1] = (x0 + 2.0 * h * acc).max(0.0).min(x[j + 1]);
            acc = (x[j + 1] - x0) / (2.0 * h);
        }
        prev_acc = acc;
        let root1 = x[j + 1].max(0.0).sqrt();
        prev_tau = segment_time_from_roots(h, root0, root1);
        carried_root = Some(root1);
    }
}

/// Limits rises of deceleration (going backward) to `jerk` by lowering `x` before them, never
/// decelerating harder than `lo(j, x_{j+1})`, the caller's most negative feasible acceleration
/// for segment `j` ending at node `j + 1` at `x_{j+1}`.
pub fn backward_sweep(s: &[f64], x: &mut [f64], jerk: f64, lo: impl FnMut(usize, f64) -> f64) {
    backward_sweep_with(s, x, jerk, lo, true, true, None);
}

/// [`backward_sweep`] then [`concave_pass`], the concave pass taking every node's `√max(x, 0)`
/// and every segment's time from the sweep, which computes them on its way (the same
/// operations on the same final values, so the same bits as the two passes one after the
/// other, tested) instead of a square root and a division per node again.
pub fn backward_sweep_and_concave_pass(
    s: &[f64],
    x: &mut [f64],
    jerk: f64,
    lo: impl FnMut(usize, f64) -> f64,
    buf: &mut JerkBuffers,
) {
    if x.len() < 3 {
        backward_sweep(s, x, jerk, lo);
        return;
    }
    backward_sweep_with(s, x, jerk, lo, true, true, Some(buf));
    concave_pass_from_times(s, x, jerk, buf);
}

/// [`backward_sweep`]; `shortcut` and `predict` as in [`forward_sweep_with`]; `record` gets
/// every segment's time from its nodes' final `√max(x, 0)` in `taus`, as [`concave_pass`]
/// computes them (for [`backward_sweep_and_concave_pass`], which needs only the times).
#[inline(always)]
fn backward_sweep_with(
    s: &[f64],
    x: &mut [f64],
    jerk: f64,
    mut lo: impl FnMut(usize, f64) -> f64,
    shortcut: bool,
    predict: bool,
    mut record: Option<&mut JerkBuffers>,
) {
    let n = x.len();
    if n < 2 {
        return;
    }
    if let Some(buf) = record.as_deref_mut() {
        buf.taus.clear();
        buf.taus.resize(n - 1, 0.0);
    }
    let mut next_acc = 0.0;
    let mut next_tau = 0.0;
    // `√max(x_{j+1}, 0)` carried from the later segment's start (final once passed).
    let mut carried_root: Option<f64> = None;
    for j in (0..n - 1).rev() {
        let h = s[j + 1] - s[j];
        if h <= 0.0 {
            carried_root = None;
            if let Some(buf) = record.as_deref_mut() {
                // Nothing moves `x_j` here (only segment j would): both ends are final.
                let (root0, root1) = (x[j].max(0.0).sqrt(), x[j + 1].max(0.0).sqrt());
                buf.taus[j] = segment_time_from_roots(h, root0, root1);
            }
            continue;
        }
        let x1 = x[j + 1];
        let root1 = carried_root.unwrap_or_else(|| x1.max(0.0).sqrt());
        // The most negative acceleration allowed before `next_acc` when the segment starts at
        // x1 - 2 h a (a higher acceleration lowers the start and lengthens the segment).
        // (The roots' sum is commutative in floating point: the same value as `segment_time`.)
        let bound = |acc: f64| {
            let t = 0.5 * (next_tau + segment_time_with_root(h, root1, x1 - 2.0 * h * acc));
            f64::min(next_acc - jerk * t, -0.5 * jerk * t)
        };
        let current = (x1 - x[j]) / (2.0 * h);
        let mut acc = current;
        // `bound` falls as the segment time grows from 0: `ceiling` (time 0, as in
        // `forward_sweep`) is at least `bound(acc)` for every `acc`.
        let half_next = 0.5 * next_tau;
        let ceiling = f64::min(next_acc - jerk * half_next, -0.5 * jerk * half_next);
        let b0 = if shortcut && current >= ceiling {
            ceiling
        } else {
            bound(current)
        };
        if current < b0 {
            let keeps = |mid: f64| mid >= bound(mid);
            // The forward form in `-a` (see `flip_estimate`): `-a <= max(-a_next + J t, J t / 2)`.
            let probes = predict_probes(predict, jerk, || flip_estimate(h, x1, root1, -next_acc, next_tau, jerk))
                .map(|(a, w)| (-a + w, -a - w));
            let steps = |ok: f64, bad: f64| sweep_bisections(ok - bad, next_acc - ok);
            let ok = solve_sweep(b0, current, keeps, steps, probes);
            // Braking later than the jerk bound asks is braking harder: keep within `lo`.
            let target = ok.max(lo(j, x1).min(0.0)).max(current);
            x[j] = (x1 - 2.0 * h * target).max(0.0).min(x[j]);
            acc = (x1 - x[j]) / (2.0 * h);
        }
        next_acc = acc;
        let root0 = x[j].max(0.0).sqrt();
        next_tau = segment_time_from_roots(h, root1, root0);
        carried_root = Some(root0);
        if let Some(buf) = record.as_deref_mut() {
            // `root1 + root0` is `root0 + root1` (commutative): the concave pass's segment time.
            buf.taus[j] = next_tau;
        }
    }
}

/// Limits drops of acceleration to `jerk` (see the module doc): `x` becomes the largest profile
/// below it whose acceleration falls by at most `J T_j` per node, with `T_j` from `x` as given.
pub fn concave_pass(s: &[f64], x: &mut [f64], jerk: f64, buf: &mut JerkBuffers) {
    let n = x.len();
    if n < 3 {
        return;
    }
    // Each node's root once (segment j's end is segment j + 1's start), and each segment's time,
    // before the serial sum: the same operations on the same values as in one loop.
    buf.roots.clear();
    buf.roots.extend(x.iter().map(|v| v.max(0.0).sqrt()));
    buf.taus.clear();
    let roots = &buf.roots[..n];
    buf.taus.extend(
        s[..n]
            .windows(2)
            .zip(roots.windows(2))
            .map(|(s, r)| segment_time_from_roots(s[1] - s[0], r[0], r[1])),
    );
    concave_pass_from_times(s, x, jerk, buf);
}

/// [`concave_pass`] with `buf.taus` holding the segment times of `x` (`n - 1` of them, `n >= 3`).
fn concave_pass_from_times(s: &[f64], x: &mut [f64], jerk: f64, buf: &mut JerkBuffers) {
    let n = x.len();
    let (s, taus) = (&s[..n], &buf.taus[..n - 1]);
    // Φ with slope (in acceleration units) rising by J T_j at every interior node, and `x + Φ`
    // (the points whose hull the pass takes) in the same loop, with Φ and the slope in
    // registers: the same operations in the same order as one loop per array.
    buf.phi.clear();
    buf.phi.resize(n, 0.0);
    buf.lifted.clear();
    buf.lifted.resize(n, 0.0);
    let (phi, lifted) = (&mut buf.phi[..n], &mut buf.lifted[..n]);
    let (mut slope, mut phi_j) = (0.0, 0.0);
    lifted[0] = x[0] + phi_j;
    let mut prev_tau = taus[0];
    for j in 1..n {
        let h = s[j] - s[j - 1];
        phi_j += 2.0 * h * slope;
        phi[j] = phi_j;
        lifted[j] = x[j] + phi_j;
        if j + 1 < n {
            let tau = taus[j];
            let t = 0.5 * (prev_tau + tau);
            if t.is_finite() {
                slope += jerk * t;
            }
            prev_tau = tau;
        }
    }
    below_lower_hull(s, x, buf);
}

/// `x` lowered to the lower convex hull of (s, x + Φ) less Φ (`buf.phi` and `buf.lifted` = `x +
/// Φ`, filled by the caller): the concave pass's second half.
fn below_lower_hull(s: &[f64], x: &mut [f64], buf: &mut JerkBuffers) {
    let n = x.len();
    // Lower convex hull of (s, x + Φ) (monotone chain). The hull's vertices keep their `x`
    // below, so the values stay those of `x` as given.
    let (s, g, phi) = (&s[..n], &buf.lifted[..n], &buf.phi[..n]);
    let hull = &mut buf.hull;
    hull.clear();
    for (k, (&sk, &gk)) in s.iter().zip(g).enumerate() {
        while let [.., p, q] = hull[..] {
            let cross = (q.s - p.s) * (gk - p.lifted) - (q.lifted - p.lifted) * (sk - p.s);
            if cross <= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(HullVertex {
            index: k,
            s: sk,
            lifted: gk,
        });
    }
    for w in hull.windows(2) {
        let (p, q) = (w[0], w[1]);
        let (gp, gq) = (p.lifted, q.lifted);
        let span = q.s - p.s;
        if span <= 0.0 {
            continue;
        }
        let inside = p.index + 1..q.index;
        let nodes = x[inside.clone()].iter_mut().zip(&s[inside.clone()]).zip(&phi[inside]);
        for ((x, &sk), &phi) in nodes {
            let hull = gp + (gq - gp) * (sk - p.s) / span;
            *x = (hull - phi).max(0.0).min(*x);
        }
    }
}

/// The largest `|a_j - a_{j-1}| / T_j` of the profile (m/s³), with rest before and after.
pub fn max_node_jerk(s: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut worst: f64 = 0.0;
    let (mut prev_acc, mut prev_tau) = (0.0, 0.0);
    for j in 0..n {
        let (acc, tau) = if j + 1 < n && s[j + 1] > s[j] {
            let h = s[j + 1] - s[j];
            ((x[j + 1] - x[j]) / (2.0 * h), segment_time(h, x[j], x[j + 1]))
        } else {
            (0.0, 0.0)
        };
        let t = 0.5 * (prev_tau + tau);
        if t > 0.0 && t.is_finite() {
            worst = worst.max((acc - prev_acc).abs() / t);
        }
        prev_acc = acc;
        prev_tau = tau;
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    /// The sweeps' bisection before it took two levels per step: one level at a time.
    fn bisect_one_level(mut ok: f64, mut bad: f64, steps: usize, keeps: impl Fn(f64) -> bool) -> f64 {
        for _ in 0..steps {
            let mid = 0.5 * (ok + bad);
            if keeps(mid) {
                ok = mid;
            } else {
                bad = mid;
            }
        }
        ok
    }

    /// The two-level bisection returns the one-level result bit for bit, for even and odd step
    /// counts, brackets in either direction, and tests like the sweeps' (a root of a jerk-bound
    /// equation) and irregular ones (not monotone, where any misstep would show).
    #[test]
    fn two_level_bisection_is_the_one_level_bisection() {
        // Seeded, so the cases are the same every run.
        let mut rng = SmallRng::seed_from_u64(0x9e37_79b9_7f4a_7c15);
        let mut uniform = move || rng.random::<f64>();
        for case in 0..20_000 {
            let (a, b) = (uniform() * 20.0 - 10.0, uniform() * 20.0 - 10.0);
            let steps = case % 11;
            let (h, x0, prev) = (0.002 * (0.5 + uniform()), uniform(), uniform() * 4.0 - 2.0);
            let root0 = x0.sqrt();
            let jerk_bound = |acc: f64| {
                let t = 0.5 * (0.004 + segment_time_with_root(h, root0, x0 + 2.0 * h * acc));
                acc <= f64::max(prev + 50.0 * t, 25.0 * t)
            };
            let wiggle = |v: f64| (v * 1e3).sin() > 0.0;
            assert_eq!(
                bisect(a, b, steps, jerk_bound).to_bits(),
                bisect_one_level(a, b, steps, jerk_bound).to_bits()
            );
            // The bracket's other end too (solve_sweep reads it), against the one-level run
            // that returns its `bad` end (the `ok` end of the negated test, swapped).
            assert_eq!(
                bisect_bracket(a, b, steps, jerk_bound).1.to_bits(),
                bisect_one_level(b, a, steps, |v| !jerk_bound(v)).to_bits()
            );
            assert_eq!(
                bisect(a, b, steps, wiggle).to_bits(),
                bisect_one_level(a, b, steps, wiggle).to_bits()
            );
        }
    }

    /// [`sweep_bisections`]' exponent-bit path gives libm's count for every ratio: random
    /// ratios over the whole exponent range, powers of two and their neighbours (a few ulps
    /// either side, where `log2` rounds onto the integer), just past the guard, below 1,
    /// zero, infinite, NaN and subnormal ratios, and negative steps.
    #[test]
    fn sweep_bisections_gives_the_libm_count() {
        let mut rng = SmallRng::seed_from_u64(0x3c6e_f372_fe94_f82b);
        let mut cases: Vec<(f64, f64)> = Vec::new();
        for _ in 0..200_000 {
            let width = rng.random::<f64>() * 2f64.powi(rng.random_range(-60..60));
            let step = rng.random::<f64>() * 2f64.powi(rng.random_range(-60..60));
            cases.push((width, step));
        }
        for e in -70..70 {
            let p = 2f64.powi(e);
            for ulps in [
                0u64,
                1,
                2,
                3,
                7,
                100,
                LOG2_GUARD_ULPS - 1,
                LOG2_GUARD_ULPS,
                LOG2_GUARD_ULPS + 1,
            ] {
                cases.push((f64::from_bits(p.to_bits() + ulps), 1.0));
                cases.push((f64::from_bits(p.to_bits() - ulps.min(p.to_bits())), 1.0));
                cases.push((p, f64::from_bits(1.0f64.to_bits() + ulps)));
            }
        }
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e-310,
            f64::MAX,
        ];
        for &a in &specials {
            for &b in &specials {
                cases.push((a, b));
            }
            cases.push((a, 0.25));
            cases.push((3.0, a));
        }
        let mut fast_path = 0;
        for &(width, step) in &cases {
            let ratio = width / step;
            fast_path +=
                usize::from(ratio > 1.0 && ratio.is_normal() && ratio.to_bits() & MANTISSA_MASK >= LOG2_GUARD_ULPS);
            assert_eq!(
                sweep_bisections(width, step),
                sweep_bisections_libm(width, step),
                "width {width:e} step {step:e}"
            );
        }
        assert!(fast_path > cases.len() / 3, "{fast_path} of {}", cases.len());
    }

    /// The sweeps' shortcut (no evaluation of the bound where the acceleration is within its
    /// value at segment time 0) and their solve by probes ([`flip_estimate`], [`solve_sweep`]),
    /// together and each alone, give the bits of evaluating the bound at every node and of the
    /// bisection by the bound alone: random profiles
    /// of rises, drops, plateaus, zeros (stops inside, as after a lowered node) and near-equal
    /// neighbours, random steps (some zero, a stop's duplicated node) and jerk limits; the
    /// bisections run at some nodes and the shortcut skips many others.
    #[test]
    fn sweep_shortcut_gives_the_bits_of_the_full_sweep() {
        let mut rng = SmallRng::seed_from_u64(0x6a09_e667_f3bc_c908);
        let mut uniform = move || rng.random::<f64>();
        let (mut lowered, mut total) = (0usize, 0usize);
        for case in 0..3_000 {
            let n = 2 + case % 300;
            let mut s = vec![0.0];
            for _ in 1..n {
                let step = if uniform() < 0.01 {
                    0.0
                } else {
                    0.004 * (0.2 + uniform())
                };
                s.push(s[s.len() - 1] + step);
            }
            let mut x = vec![0.0; n];
            let mut level: f64 = 0.0;
            for v in x.iter_mut().take(n - 1).skip(1) {
                level = match (uniform() * 10.0) as usize {
                    0 => 0.0,
                    1 => level * (1.0 + 1e-15 * (uniform() - 0.5)),
                    2..=4 => level,
                    _ => (level + 0.1 * (uniform() - 0.45)).clamp(0.0, 4.0),
                };
                *v = level;
            }
            let jerk = [50.0 * 0.95, 5.0, 1e4][case % 3];
            let lo = |j: usize, x_end: f64| -8.0 - (j as f64 * 0.01) - x_end;
            // Both fast paths, each alone, and neither.
            let (mut fast, mut full) = (x.clone(), x.clone());
            let (mut shortcut_only, mut predict_only) = (x.clone(), x.clone());
            forward_sweep_with(&s, &mut fast, jerk, true, true);
            forward_sweep_with(&s, &mut full, jerk, false, false);
            forward_sweep_with(&s, &mut shortcut_only, jerk, true, false);
            forward_sweep_with(&s, &mut predict_only, jerk, false, true);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&full), "forward, case {case}");
            assert_eq!(bits(&shortcut_only), bits(&full), "forward, case {case}");
            assert_eq!(bits(&predict_only), bits(&full), "forward, case {case}");
            let after_forward = fast.clone();
            backward_sweep_with(&s, &mut fast, jerk, lo, true, true, None);
            backward_sweep_with(&s, &mut full, jerk, lo, false, false, None);
            backward_sweep_with(&s, &mut shortcut_only, jerk, lo, true, false, None);
            backward_sweep_with(&s, &mut predict_only, jerk, lo, false, true, None);
            assert_eq!(bits(&fast), bits(&full), "backward, case {case}");
            assert_eq!(bits(&shortcut_only), bits(&full), "backward, case {case}");
            assert_eq!(bits(&predict_only), bits(&full), "backward, case {case}");
            lowered += x.iter().zip(&after_forward).filter(|(a, b)| a != b).count();
            lowered += after_forward.iter().zip(&fast).filter(|(a, b)| a != b).count();
            total += 2 * n;
        }
        // The sweeps lower some nodes (the bisections run) and leave most alone.
        assert!(lowered > total / 50 && lowered < total / 2, "{lowered} of {total}");
    }

    /// [`solve_sweep`] with probes gives the bits of the solve by `keeps` alone, for the
    /// sweeps' tests (forward and backward form, random nodes like the sweeps': near a stop,
    /// mid-stretch, after a deceleration) with [`flip_estimate`]'s probes and with probes that are
    /// wrong (shifted past the flip, swapped, NaN, a zero width) or so wide that midpoints fall
    /// between them, where its fallback must act;
    /// and the estimate's probes hold on nearly every sweep-like case (the fast path is taken).
    #[test]
    fn solve_by_probes_gives_the_bits_of_the_solve_by_the_test() {
        let mut rng = SmallRng::seed_from_u64(0xbb67_ae85_84ca_a73b);
        let mut uniform = move || rng.random::<f64>();
        let (mut verified, mut cases) = (0usize, 0usize);
        for case in 0..40_000 {
            let h = 0.004 * (0.05 + uniform());
            let x = match case % 4 {
                0 => 0.0,
                1 => 1e-6 * uniform(),
                _ => 4.0 * uniform(),
            };
            let root = x.sqrt();
            let prev_acc = match case % 5 {
                0 => 0.0,
                1 => -3.0 * uniform(),
                _ => 6.0 * (uniform() - 0.3),
            };
            let prev_tau = if case % 7 == 0 { 0.0 } else { 0.02 * uniform() };
            let jerk = [47.5, 5.0, 1e4][case % 3];
            let bound = |acc: f64| {
                let t = 0.5 * (prev_tau + segment_time_with_root(h, root, x + 2.0 * h * acc));
                f64::max(prev_acc + jerk * t, 0.5 * jerk * t)
            };
            // The forward form at `acc`, and the backward form of the same node at `-acc`.
            let keeps = |mid: f64| mid <= bound(mid);
            let keeps_backward = |mid: f64| -mid <= bound(-mid);
            let current = bound(0.0) * (1.0 + 1e3 * uniform()) + 100.0 * uniform();
            let b0 = bound(current);
            let lowered = current > b0;
            if !lowered {
                continue;
            }
            let steps = |ok: f64, bad: f64| sweep_bisections(bad - ok, ok - prev_acc);
            let steps_backward = |ok: f64, bad: f64| sweep_bisections(ok - bad, -prev_acc - ok);
            let reference = solve_sweep(b0, current, keeps, steps, None);
            let reference_backward = solve_sweep(-b0, -current, keeps_backward, steps_backward, None);
            let estimate = flip_estimate(h, x, root, prev_acc, prev_tau, jerk);
            cases += 1;
            if let Some((a, w)) = estimate {
                verified += usize::from(keeps(a - w) && !keeps(a + w));
            }
            let (a, w) = estimate.unwrap_or((b0, 0.0));
            let wrong = uniform() * (current - b0);
            for probes in [
                Some((a - w, a + w)),
                Some((a + w, a - w)),
                Some((a - w + wrong, a + w + wrong)),
                Some((a - w - wrong, a + w - wrong)),
                Some((a, a)),
                Some((f64::NAN, a + w)),
                // Verified, but so wide that midpoints fall between them.
                Some((b0, current)),
                Some((a - 1e3 * w, a + 1e3 * w)),
            ] {
                let fast = solve_sweep(b0, current, keeps, steps, probes);
                assert_eq!(fast.to_bits(), reference.to_bits(), "case {case}, probes {probes:?}");
                let probes_backward = probes.map(|(ok, bad)| (-ok, -bad));
                let fast = solve_sweep(-b0, -current, keeps_backward, steps_backward, probes_backward);
                assert_eq!(fast.to_bits(), reference_backward.to_bits(), "backward, case {case}");
            }
        }
        assert!(
            cases > 20_000 && verified as f64 > 0.99 * cases as f64,
            "{verified} of {cases}"
        );
    }

    /// [`concave_pass`] before its roots and segment times got their own loops: one loop.
    fn concave_pass_one_loop(s: &[f64], x: &mut [f64], jerk: f64, buf: &mut JerkBuffers) {
        let n = x.len();
        if n < 3 {
            return;
        }
        // Φ with slope (in acceleration units) rising by J T_j at every interior node.
        buf.phi.clear();
        buf.phi.resize(n, 0.0);
        let mut slope = 0.0;
        let root = |v: f64| v.max(0.0).sqrt();
        // Each node's root once: segment j's end is segment j + 1's start.
        let mut root_j = root(x[1]);
        let mut prev_tau = segment_time_from_roots(s[1] - s[0], root(x[0]), root_j);
        for j in 1..n {
            let h = s[j] - s[j - 1];
            buf.phi[j] = buf.phi[j - 1] + 2.0 * h * slope;
            if j + 1 < n {
                let root_next = root(x[j + 1]);
                let tau = segment_time_from_roots(s[j + 1] - s[j], root_j, root_next);
                root_j = root_next;
                let t = 0.5 * (prev_tau + tau);
                if t.is_finite() {
                    slope += jerk * t;
                }
                prev_tau = tau;
            }
        }
        below_lower_hull_by_index(s, x, buf);
    }

    /// [`below_lower_hull`] before its hull kept each vertex's values (an index per vertex, its
    /// values looked up at every test) and before `x + Φ` came from the caller.
    fn below_lower_hull_by_index(s: &[f64], x: &mut [f64], buf: &mut JerkBuffers) {
        let n = x.len();
        buf.lifted.clear();
        buf.lifted.extend(x.iter().zip(&buf.phi).map(|(x, phi)| x + phi));
        let g = &buf.lifted[..n];
        let mut hull: Vec<usize> = Vec::new();
        for k in 0..n {
            while hull.len() >= 2 {
                let (p, q) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                let cross = (s[q] - s[p]) * (g[k] - g[p]) - (g[q] - g[p]) * (s[k] - s[p]);
                if cross <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(k);
        }
        for w in 1..hull.len() {
            let (p, q) = (hull[w - 1], hull[w]);
            let (gp, gq) = (g[p], g[q]);
            let span = s[q] - s[p];
            if span <= 0.0 {
                continue;
            }
            for k in p + 1..q {
                let hull = gp + (gq - gp) * (s[k] - s[p]) / span;
                x[k] = (hull - buf.phi[k]).max(0.0).min(x[k]);
            }
        }
    }

    /// [`concave_pass`] gives the bits of the one-loop pass it replaces: random profiles with
    /// stops inside, plateaus, zero-length segments (a stop's duplicated node) and negative
    /// values (clamped to zero in the roots), at three jerk limits.
    #[test]
    fn concave_pass_gives_the_bits_of_the_one_loop_pass() {
        let mut rng = SmallRng::seed_from_u64(0x1f83_d9ab_fb41_bd6b);
        let mut uniform = move || rng.random::<f64>();
        let (mut buf, mut buf_ref) = (JerkBuffers::default(), JerkBuffers::default());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut lowered = 0;
        for case in 0..3_000 {
            let n = 3 + case % 300;
            let mut s = vec![0.0];
            for _ in 1..n {
                let step = if uniform() < 0.02 {
                    0.0
                } else {
                    0.004 * (0.2 + uniform())
                };
                s.push(s[s.len() - 1] + step);
            }
            let x: Vec<f64> = (0..n)
                .map(|_| match (uniform() * 20.0) as usize {
                    0 => 0.0,
                    1 => -1e-3 * uniform(),
                    _ => 4.0 * uniform(),
                })
                .collect();
            let jerk = [47.5, 5.0, 1e4][case % 3];
            let (mut fast, mut reference) = (x.clone(), x.clone());
            concave_pass(&s, &mut fast, jerk, &mut buf);
            concave_pass_one_loop(&s, &mut reference, jerk, &mut buf_ref);
            assert_eq!(bits(&fast), bits(&reference), "case {case}");
            lowered += x.iter().zip(&fast).filter(|(a, b)| a != b).count();
        }
        assert!(lowered > 10_000, "{lowered}");
    }

    /// [`backward_sweep_and_concave_pass`] gives the bits of [`backward_sweep`] then
    /// [`concave_pass`]: random profiles (stops inside, plateaus, negative values, zero-length
    /// segments, also at either end) after a forward sweep, at three jerk limits; both passes
    /// lower nodes.
    #[test]
    fn backward_and_concave_in_one_give_the_bits_of_the_two_passes() {
        let mut rng = SmallRng::seed_from_u64(0x510e_527f_ade6_82d1);
        let mut uniform = move || rng.random::<f64>();
        let (mut buf, mut buf_ref) = (JerkBuffers::default(), JerkBuffers::default());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mut lowered_backward, mut lowered_concave) = (0, 0);
        for case in 0..3_000 {
            let n = 2 + case % 300;
            let mut s = vec![0.0];
            for k in 1..n {
                let zero = uniform() < 0.02 || (case % 7 == 0 && (k == 1 || k == n - 1));
                let step = if zero { 0.0 } else { 0.004 * (0.2 + uniform()) };
                s.push(s[s.len() - 1] + step);
            }
            let mut x: Vec<f64> = (0..n)
                .map(|_| match (uniform() * 20.0) as usize {
                    0 => 0.0,
                    1 => -1e-3 * uniform(),
                    _ => 4.0 * uniform(),
                })
                .collect();
            let jerk = [47.5, 5.0, 1e4][case % 3];
            forward_sweep(&s, &mut x, jerk);
            let lo = |j: usize, x_end: f64| -8.0 - (j as f64 * 0.01) - x_end;
            let (mut fast, mut reference) = (x.clone(), x.clone());
            backward_sweep_and_concave_pass(&s, &mut fast, jerk, lo, &mut buf);
            backward_sweep(&s, &mut reference, jerk, lo);
            let after_backward = reference.clone();
            concave_pass(&s, &mut reference, jerk, &mut buf_ref);
            assert_eq!(bits(&fast), bits(&reference), "case {case}");
            lowered_backward += x.iter().zip(&after_backward).filter(|(a, b)| a != b).count();
            lowered_concave += after_backward.iter().zip(&reference).filter(|(a, b)| a != b).count();
        }
        assert!(
            lowered_backward > 1_000 && lowered_concave > 1_000,
            "{lowered_backward} {lowered_concave}"
        );
    }

    /// A trapezoid-like profile with a dip: the three passes bring the node jerk under the limit
    /// and only lower the profile.
    #[test]
    fn passes_bound_the_node_jerk_and_only_lower() {
        let n = 801;
        let s: Vec<f64> = (0..n).map(|k| k as f64 * 0.001).collect();
        let acc = 8.0;
        let limit = |v: f64| {
            // cruise 1 m/s with a dip to 0.4 m/s in the middle
            let d = (v - 0.4).abs() * 2.0;
            (0.16 + d * d).min(1.0)
        };
        let mut x: Vec<f64> = s.iter().map(|&si| limit(si)).collect();
        x[0] = 0.0;
        x[n - 1] = 0.0;
        for j in 0..n - 1 {
            x[j + 1] = x[j + 1].min(x[j] + 2.0 * 0.001 * acc);
        }
        for j in (0..n - 1).rev() {
            x[j] = x[j].min(x[j + 1] + 2.0 * 0.001 * acc);
        }
        let before = x.clone();
        let jerk = 50.0;
        assert!(max_node_jerk(&s, &x) > 10.0 * jerk);
        let mut buf = JerkBuffers::default();
        forward_sweep(&s, &mut x, jerk);
        backward_sweep(&s, &mut x, jerk, |_, _| -acc);
        concave_pass(&s, &mut x, jerk, &mut buf);
        let worst = max_node_jerk(&s, &x);
        assert!(worst <= jerk * (1.0 + 1e-9), "node jerk {worst}");
        assert!(x.iter().zip(&before).all(|(a, b)| a <= b));
        // Still moving everywhere inside the stretch.
        assert!(x[1..n - 1].iter().all(|&v| v > 0.0));
    }

    /// Nodes of one stop-to-stop stretch of length `len` laid out as `MotionPlanner::new` does:
    /// near each stop at every `ramp_dt` of the jerk phase `s = J t³ / 6`, until they are `step`
    /// apart, then evenly at about `step`.
    fn stretch_nodes(len: f64, step: f64, ramp_dt: f64, jerk: f64) -> Vec<f64> {
        let mut near = vec![0.0];
        for i in 1.. {
            let d = jerk * (i as f64 * ramp_dt).powi(3) / 6.0;
            if d - near[near.len() - 1] >= step || d >= 0.25 * len {
                break;
            }
            near.push(d);
        }
        let edge = near[near.len() - 1];
        let steps = ((len - 2.0 * edge) / step).ceil().max(2.0) as usize;
        let mut s = near.clone();
        s.extend((1..steps).map(|k| edge + (len - 2.0 * edge) * k as f64 / steps as f64));
        s.extend(near.iter().rev().map(|d| len - d));
        s
    }

    /// A straight stop-to-stop stretch with only a speed limit: the passes give the analytic
    /// S-curve (jerk `J` up to the peak acceleration `sqrt(v J)`, then down, both ways) within
    /// 0.3 % of its time, on any node layout. Before the sweeps' bracket was narrowed relative to
    /// the acceleration step, the first nodes after each stop started hundreds of times too slowly
    /// (33 % too long here), and a finer grid made it worse.
    #[test]
    fn a_stop_to_stop_stretch_takes_the_s_curve_time_on_any_grid() {
        let (len, v, jerk): (f64, f64, f64) = (0.6, 1.0, 47.5);
        let ramp_time = 2.0 * (v / jerk).sqrt();
        let ramp_length = v * (v / jerk).sqrt();
        let exact = 2.0 * ramp_time + (len - 2.0 * ramp_length) / v;
        let mut buf = JerkBuffers::default();
        for (step, ramp_dt) in [
            (0.004, 0.004),
            (0.004, 0.008),
            (0.004, 0.001),
            (0.001, 0.004),
            (0.001, 0.001),
            (0.0002, 0.0002),
        ] {
            let s = stretch_nodes(len, step, ramp_dt, jerk);
            let n = s.len();
            let mut x = vec![v * v; n];
            (x[0], x[n - 1]) = (0.0, 0.0);
            for _ in 0..3 {
                forward_sweep(&s, &mut x, jerk);
                backward_sweep(&s, &mut x, jerk, |_, _| f64::NEG_INFINITY);
                concave_pass(&s, &mut x, jerk, &mut buf);
            }
            let time: f64 = (0..n - 1).map(|j| segment_time(s[j + 1] - s[j], x[j], x[j + 1])).sum();
            let rel = time / exact - 1.0;
            assert!(
                (0.0..3e-3).contains(&rel),
                "step {step} m, ramp nodes every {ramp_dt} s: {time} s against the S-curve's {exact} s ({rel:.3e})"
            );
            assert!(max_node_jerk(&s, &x) <= jerk * (1.0 + 1e-9));
        }
    }
}
