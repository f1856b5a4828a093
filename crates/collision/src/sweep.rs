//! Conservative advancement along a sampled motion: which samples of a joint trajectory the
//! two-stage check ([`CollisionModel::check`]) must still see, the others being proven clear.
//!
//! Every item the check tests (a body against the floor, against an obstacle, a pair of bodies)
//! gets a certificate at an anchor sample: a lower bound `D` of its distance there (bounding
//! spheres, the boxes' face axes, and only when those are too weak the shapes' exact distance).
//! From the anchor, the item's bodies move relative to each other by at most `Σ_j lever_j · V_j`
//! (m), `V_j` the joint's travel between the two samples (the sum of its steps, which bounds its
//! excursion) and `lever_j` the item's lever arms ([`CollisionModel::motion_margin`]'s bound). So
//! the item stays clear at every sample whose travel from the anchor keeps that sum below `D`
//! minus the clearance: a pair far apart is certified for many samples at once, and a sample needs
//! a new check only when some item's certificate runs out there. Samples that no certificate
//! covers go to the caller's exact check, in order, so the first sample in contact and its contact
//! are those of checking every sample.

use crate::model::{CollisionBody, CollisionData, CollisionModel, MARGIN_SLACK_M};
use crate::obb::Obb;
use crate::shape::{to_parry, PlacedShape};
use ps_kinematics::{Chain, KinematicsError};
use ps_model::Pose;

/// Longest look-ahead (samples) from the first uncertified sample to the anchor of its new
/// certificates: the anchor sits ahead, so its certificate covers samples on both sides.
const MAX_LEAD_SAMPLES: usize = 64;
/// The look-ahead a sweep starts with.
const START_LEAD_SAMPLES: usize = 8;

/// One distance the check tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Item {
    /// Body against the floor.
    Floor(usize),
    /// Body against an obstacle.
    Obstacle(usize, usize),
    /// Two bodies.
    Pair(usize, usize),
}

/// Per-thread scratch of the sweep (in [`CollisionData`]).
#[derive(Clone, Debug, Default)]
pub struct SweepData {
    items: Vec<Item>,
    /// Per item, one lever arm (m per rad or m per m) per joint of its relative motion.
    levers: Vec<f64>,
    /// Per sample, per joint (sample-major, `travel[k * dof + j]`): the travel from sample 0 (the
    /// sum of the absolute steps).
    travel: Vec<f64>,
    /// Per item: every sample from the current one up to this (exclusive) is proven clear.
    clear_until: Vec<usize>,
    dof: usize,
    samples: usize,
    lead: usize,
    /// Counters: certificates made (items bounded at an anchor), anchors posed, exact distances.
    pub stats: SweepStats,
}

/// Counters of the sweep.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SweepStats {
    pub anchors: u64,
    pub bounds: u64,
    pub exact_distances: u64,
}

impl CollisionModel {
    /// Starts a sweep over the configurations in `q_samples`, one after the other (one value per
    /// joint each, as [`ps_motion`]'s `MotionWorkspace::q`): their travel and the items of the
    /// check. [`KinematicsError::WrongLength`] unless its length is a multiple of the joints.
    pub fn sweep_begin(&self, q_samples: &[f64], data: &mut CollisionData) -> Result<(), KinematicsError> {
        let dof = self.dof();
        if dof == 0 || !q_samples.len().is_multiple_of(dof) {
            return Err(KinematicsError::WrongLength {
                what: "q_samples",
                expected: dof * (q_samples.len() / dof.max(1)),
                got: q_samples.len(),
            });
        }
        let samples = q_samples.len() / dof;
        let s = &mut data.sweep;
        s.dof = dof;
        s.samples = samples;
        s.stats = SweepStats::default();
        s.lead = START_LEAD_SAMPLES;
        s.items.clear();
        if self.floor_z.is_some() {
            s.items.extend(
                (0..self.bodies.len())
                    .filter(|&i| self.bodies[i].frame != 0)
                    .map(Item::Floor),
            );
        }
        for o in 0..self.obstacles.len() {
            s.items.extend((0..self.bodies.len()).map(|i| Item::Obstacle(o, i)));
        }
        s.items.extend(self.pairs.iter().map(|&(i, j)| Item::Pair(i, j)));
        s.levers.clear();
        for &item in &s.items {
            // The moving body and the frame it moves relative to (as clear_within's margins).
            let (body, first) = match item {
                Item::Floor(i) | Item::Obstacle(_, i) => (i, 0),
                Item::Pair(i, j) => {
                    let (a, b) = (&self.bodies[i], &self.bodies[j]);
                    if a.frame <= b.frame {
                        (j, a.frame)
                    } else {
                        (i, b.frame)
                    }
                }
            };
            let lever = &self.bodies[body].lever_arm_m;
            // Against the floor only the vertical motion counts: a turn about axis 1 moves a point
            // at `(z × axis 1) · (ω × r)`, at most `|z × axis 1|` of its speed (0 for a vertical
            // axis 1: the robot turning on its base neither lifts nor lowers anything).
            let tilt = |m: usize| match item {
                Item::Floor(_) if m == 0 => self.first_axis_tilt,
                _ => 1.0,
            };
            s.levers
                .extend((0..dof).map(|m| if m < first { 0.0 } else { lever[m] * tilt(m) }));
        }
        s.clear_until.clear();
        s.clear_until.resize(s.items.len(), 0);
        // Sample-major: a margin between two samples reads two rows of `dof` values (two cache
        // lines, not a line per joint); each row is the one before plus the steps.
        travel_rows(q_samples, dof, &mut s.travel);
        debug_assert_eq!(s.travel.len(), samples * dof);
        Ok(())
    }

    /// The first sample at or after `from` of the sweep begun by [`Self::sweep_begin`] (with the
    /// same `q_samples`) that is not proven clear, or the sample count when all are: the caller checks
    /// that sample with [`Self::check`] and continues after it. Samples skipped are clear: the
    /// check would find no contact there. Only robots whose motion margins bound every body
    /// ([`Self::sweepable`]) are swept; for others every sample is returned.
    pub fn sweep_next(
        &self,
        chain: &Chain,
        from: usize,
        q_samples: &[f64],
        data: &mut CollisionData,
    ) -> Result<usize, KinematicsError> {
        let n = data.sweep.samples;
        if !self.sweepable() {
            return Ok(from.min(n));
        }
        let mut k = from;
        let mut retry_at_k = false;
        // The first sample not proven clear for every item (the least `clear_until`, or n),
        // kept up to date by the items' loop below.
        let mut until = data.sweep.clear_until.iter().copied().min().unwrap_or(n);
        while k < n {
            if until > k {
                k = until;
                continue;
            }
            let lead = if retry_at_k { 0 } else { data.sweep.lead };
            let anchor = (k + lead).min(n - 1);
            let dof = data.sweep.dof;
            let q_anchor = q_samples
                .get(anchor * dof..(anchor + 1) * dof)
                .ok_or(KinematicsError::WrongLength {
                    what: "q_samples",
                    expected: n * dof,
                    got: q_samples.len(),
                })?;
            chain.body_poses(q_anchor, &mut data.body_in_base)?;
            self.pose_boxes(data);
            data.sweep.stats.anchors += 1;
            let reach = (anchor + data.sweep.lead).min(n - 1);
            let mut covered = true;
            // The shortest new certificate of an expired item, from the anchor on (samples).
            let mut radius = usize::MAX;
            let mut least = n;
            for p in 0..data.sweep.items.len() {
                let expired = data.sweep.clear_until[p] <= k;
                if !expired && data.sweep.clear_until[p] > reach {
                    least = least.min(data.sweep.clear_until[p]);
                    continue;
                }
                let (back, ahead) = (
                    data.sweep.travel_margin(p, k, anchor),
                    data.sweep.travel_margin(p, anchor, reach),
                );
                // Cheap bounds that reach `ahead` stop there; the exact distance only for an
                // expired item that they cannot certify at k.
                let slack = self.item_slack(data, p, back.max(ahead), back, expired);
                if back < slack {
                    // The margin grew by `ahead` over the `reach - anchor` samples ahead.
                    let guess = if ahead > 0.0 {
                        (slack / ahead * (reach - anchor) as f64).min(n as f64) as usize
                    } else {
                        n
                    };
                    let end = data.sweep.clear_end(p, anchor, slack, guess);
                    data.sweep.clear_until[p] = data.sweep.clear_until[p].max(end);
                    if expired {
                        radius = radius.min(end - anchor);
                    }
                } else if expired {
                    covered = false;
                }
                least = least.min(data.sweep.clear_until[p]);
            }
            until = least;
            if covered {
                retry_at_k = false;
                // The next anchor about as far ahead as this one's certificates reached, a little
                // less so that they reach back to where they are needed.
                if radius != usize::MAX {
                    data.sweep.lead = (radius - radius / 4).clamp(1, MAX_LEAD_SAMPLES);
                }
            } else if anchor > k {
                // Too far ahead: shorter leads from now on, and an anchor at k itself.
                retry_at_k = true;
                data.sweep.lead /= 2;
            } else {
                return Ok(k);
            }
        }
        Ok(n)
    }

    /// The sweep's counters (since the data was made).
    pub fn sweep_stats(&self, data: &CollisionData) -> SweepStats {
        data.sweep.stats.clone()
    }

    /// A lower bound of item `p`'s distance at the posed configuration less the clearance and
    /// [`MARGIN_SLACK_M`] (m): no sample whose motion margin from here is below it can be in
    /// contact. Cheap bounds first (the faces of the boxes only when the spheres stay below
    /// `want`); the shapes' exact distance only when `exact` and the cheap ones stay at or below
    /// `need`.
    fn item_slack(&self, data: &mut CollisionData, p: usize, want: f64, need: f64, exact: bool) -> f64 {
        data.sweep.stats.bounds += 1;
        let threshold = self.clearance + MARGIN_SLACK_M;
        let bound = match data.sweep.items[p] {
            Item::Floor(i) => {
                let floor = self.floor_z.unwrap_or(f64::NEG_INFINITY);
                let cheap = self.bodies[i].obb.min_z(&data.obb_world[i]) - floor;
                if cheap - threshold > need || !exact {
                    cheap
                } else {
                    data.sweep.stats.exact_distances += 1;
                    self.lowest_point(data, i) - floor
                }
            }
            Item::Obstacle(o, i) => {
                let (b, ob) = (&self.bodies[i], &self.obstacles[o]);
                let body = Side::body(b, &data.obb_world[i], &data.body_in_base);
                let obstacle = Side {
                    obb: &ob.obb,
                    box_in_base: &ob.obb.box_in_body,
                    shapes: &ob.shapes,
                    shapes_frame_in_base: &Pose::IDENTITY,
                };
                boxes_then_shapes(&body, &obstacle, want, need, threshold, exact, &mut data.sweep.stats)
            }
            Item::Pair(i, j) => {
                let (a, b) = (&self.bodies[i], &self.bodies[j]);
                let first = Side::body(a, &data.obb_world[i], &data.body_in_base);
                let second = Side::body(b, &data.obb_world[j], &data.body_in_base);
                boxes_then_shapes(&first, &second, want, need, threshold, exact, &mut data.sweep.stats)
            }
        };
        bound - threshold
    }
}

/// One side of a distance [`CollisionModel::item_slack`] bounds: its box (in the robot's base
/// frame) and its shapes (in a frame given in the base frame).
struct Side<'a> {
    obb: &'a Obb,
    box_in_base: &'a Pose,
    shapes: &'a [PlacedShape],
    shapes_frame_in_base: &'a Pose,
}

impl<'a> Side<'a> {
    /// A robot body posed at `box_in_base`, its frames' poses in `body_in_base`.
    fn body(body: &'a CollisionBody, box_in_base: &'a Pose, body_in_base: &'a [Pose]) -> Side<'a> {
        Side {
            obb: &body.obb,
            box_in_base,
            shapes: &body.shapes,
            shapes_frame_in_base: &body_in_base[body.frame],
        }
    }
}

/// A lower bound (m) of the distance between two sides: [`box_distance_bound`] (to `want` plus
/// `threshold`, its edge axes below `need` plus it), and only when `exact` and that bound less
/// `threshold` stays at or below `need`, the shapes' exact distance (counted in `stats`), never
/// below the boxes' bound.
fn boxes_then_shapes(
    a: &Side,
    b: &Side,
    want: f64,
    need: f64,
    threshold: f64,
    exact: bool,
    stats: &mut SweepStats,
) -> f64 {
    let cheap = box_distance_bound(
        a.obb,
        a.box_in_base,
        b.obb,
        b.box_in_base,
        want + threshold,
        need + threshold,
    );
    if cheap - threshold > need || !exact {
        cheap
    } else {
        stats.exact_distances += 1;
        shapes_distance(a.shapes, a.shapes_frame_in_base, b.shapes, b.shapes_frame_in_base).max(cheap)
    }
}

impl SweepData {
    /// Item `p`'s motion margin (m) between samples `from <= to`: its lever arms times the
    /// joints' travel. The travel sums rounded steps; their rounding (below 1e-12 rad over a
    /// path) is far inside [`MARGIN_SLACK_M`].
    #[inline(always)]
    fn travel_margin(&self, p: usize, from: usize, to: usize) -> f64 {
        let d = self.dof;
        // Six joints (every bundled robot): rows of known length, the sum unrolled; the same
        // operations in the same order as the general loop.
        if d == SIX_JOINTS {
            let (levers, _) = self.levers.as_chunks::<SIX_JOINTS>();
            let (rows, _) = self.travel.as_chunks::<SIX_JOINTS>();
            if let (Some(lever), Some(at_from), Some(at_to)) = (levers.get(p), rows.get(from), rows.get(to)) {
                return lever_sum(lever, at_from, at_to);
            }
        }
        lever_sum(
            &self.levers[p * d..(p + 1) * d],
            &self.travel[from * d..(from + 1) * d],
            &self.travel[to * d..(to + 1) * d],
        )
    }

    /// One past the last sample from `anchor` on whose margin from it stays below `slack`
    /// (> 0 at the anchor itself): galloping from `guess` samples past the anchor (the margin
    /// grows about linearly, so a guess from its growth so far is near), then bisecting.
    #[inline]
    fn clear_end(&self, p: usize, anchor: usize, slack: f64, guess: usize) -> usize {
        let d = self.dof;
        // Six joints: the item's levers and the anchor's row looked up once, each probe reads
        // one row (the margin's operations in `travel_margin`'s order: the same bits).
        let (rows, _) = self.travel.as_chunks::<SIX_JOINTS>();
        if let (Ok(lever), Some(at_anchor)) = (
            <&[f64; SIX_JOINTS]>::try_from(&self.levers[p * d..(p + 1) * d]),
            rows.get(anchor),
        ) {
            if rows.len() == self.samples {
                return self.clear_end_by(anchor, guess, |to| lever_sum(lever, at_anchor, &rows[to]) < slack);
            }
        }
        self.clear_end_by(anchor, guess, |to| self.travel_margin(p, anchor, to) < slack)
    }

    /// [`Self::clear_end`]'s search with `clear(to)` the test `margin(anchor, to) < slack`.
    #[inline(always)]
    fn clear_end_by(&self, anchor: usize, guess: usize, clear: impl Fn(usize) -> bool) -> usize {
        // Invariant: margin(anchor, lo) < slack; every sample at or past hi fails.
        let (mut lo, mut hi) = (anchor, self.samples);
        let first = guess - guess / 8;
        let mut step = first.max(1);
        while lo + step < hi {
            if clear(lo + step) {
                lo += step;
                step = if lo - anchor == first {
                    (guess / 8).max(1)
                } else {
                    step * 2
                };
            } else {
                hi = lo + step;
                break;
            }
        }
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            // A select rather than a branch: the bisection's outcomes are unpredictable.
            let clear = clear(mid);
            (lo, hi) = if clear { (mid, hi) } else { (lo, mid) };
        }
        lo + 1
    }
}

/// The row length [`SweepData::travel_margin`] specialises for.
const SIX_JOINTS: usize = 6;

/// Sets `travel` to one row of `dof` values per row of `q_samples`: each joint's travel from
/// sample 0, row 0 zero and row k row k - 1 plus `|q_k - q_(k-1)|` joint by joint. Written row
/// by row (no zero fill first: a fill of the whole table cost as much as the sums).
#[inline]
fn travel_rows(q_samples: &[f64], dof: usize, travel: &mut Vec<f64>) {
    travel.clear();
    let rows = q_samples.len() / dof.max(1);
    travel.reserve(rows * dof);
    if rows == 0 {
        return;
    }
    if dof == SIX_JOINTS {
        // Six joints: the running sums stay in registers, one row stored per sample.
        let (q_rows, _) = q_samples.as_chunks::<SIX_JOINTS>();
        let mut sum = [0.0; SIX_JOINTS];
        travel.extend_from_slice(&sum);
        for q_pair in q_rows.windows(2) {
            for ((t, a), b) in sum.iter_mut().zip(&q_pair[1]).zip(&q_pair[0]) {
                *t += (a - b).abs();
            }
            travel.extend_from_slice(&sum);
        }
        return;
    }
    travel.resize(dof, 0.0);
    for i in dof..rows * dof {
        let t = travel[i - dof] + (q_samples[i] - q_samples[i - dof]).abs();
        travel.push(t);
    }
}

/// `Σ_j lever_j · (to_j - from_j)`, in joint order.
#[inline(always)]
fn lever_sum(lever: &[f64], from: &[f64], to: &[f64]) -> f64 {
    lever
        .iter()
        .zip(to.iter().zip(from))
        .map(|(l, (t_to, t_from))| l * (t_to - t_from))
        .sum()
}

/// A lower bound (m) of the distance between two boxes (box frames `a_world`, `b_world`): their
/// bounding spheres'; when that is at most `enough`, the largest gap along the six face axes; when
/// that is at most `edges_below`, also along the nine axes across an edge of each (a projection
/// onto a unit axis does not lengthen any distance: every gap bounds it). Negative when they may
/// touch.
#[inline]
pub(crate) fn box_distance_bound(
    a: &Obb,
    a_world: &Pose,
    b: &Obb,
    b_world: &Pose,
    enough: f64,
    edges_below: f64,
) -> f64 {
    let d = b_world.translation - a_world.translation;
    let spheres = d.norm() - a.bounding_radius() - b.bounding_radius();
    if spheres > enough {
        return spheres;
    }
    // In a's box frame: b's axes are the columns of r, the centres t apart.
    let r = a_world.rotation.transpose() * b_world.rotation;
    let t = a_world.rotation.transpose() * d;
    let (ha, hb) = (&a.half_extents, &b.half_extents);
    let abs_r = r.abs();
    let mut gap = spheres;
    for i in 0..3 {
        let extent = ha[i] + hb[0] * abs_r[(i, 0)] + hb[1] * abs_r[(i, 1)] + hb[2] * abs_r[(i, 2)];
        gap = gap.max(t[i].abs() - extent);
    }
    for j in 0..3 {
        let along = t[0] * r[(0, j)] + t[1] * r[(1, j)] + t[2] * r[(2, j)];
        let extent = ha[0] * abs_r[(0, j)] + ha[1] * abs_r[(1, j)] + ha[2] * abs_r[(2, j)] + hb[j];
        gap = gap.max(along.abs() - extent);
    }
    if gap > edges_below {
        return gap;
    }
    for i in 0..3 {
        for j in 0..3 {
            // e_i × r_j written out: `cross`'s components, its products by 0 and 1 done (equal
            // but for the sign of a zero, which only meets `abs` and sums with other terms).
            let (c0, c1, c2) = (r[(0, j)], r[(1, j)], r[(2, j)]);
            let axis = match i {
                0 => nalgebra::Vector3::new(0.0, -c2, c1),
                1 => nalgebra::Vector3::new(c2, 0.0, -c0),
                _ => nalgebra::Vector3::new(-c1, c0, 0.0),
            };
            let length = axis.norm();
            // Nearly parallel edges: the face axes bound that direction already.
            if length < EDGE_AXIS_MIN {
                continue;
            }
            let extent_a = ha[0] * axis[0].abs() + ha[1] * axis[1].abs() + ha[2] * axis[2].abs();
            let extent_b: f64 = (0..3).map(|l| hb[l] * axis.dot(&r.column(l)).abs()).sum();
            gap = gap.max((axis.dot(&t).abs() - extent_a - extent_b) / length);
        }
    }
    gap
}

/// Cross-edge axes shorter than this (the sine of the angle between the edges) are skipped.
const EDGE_AXIS_MIN: f64 = 1e-6;

/// The smallest distance (m) between a shape of one set and a shape of the other (parry's
/// distance; a pair it cannot measure counts as touching).
fn shapes_distance(a: &[PlacedShape], a_frame: &Pose, b: &[PlacedShape], b_frame: &Pose) -> f64 {
    let mut least = f64::INFINITY;
    for sa in a {
        let pa = to_parry(&a_frame.compose(&sa.shape_in_body));
        for sb in b {
            let pb = to_parry(&b_frame.compose(&sb.shape_in_body));
            let d = parry3d_f64::query::distance(&pa, &*sa.shape, &pb, &*sb.shape).map_or(0.0, |d| d.distance);
            least = least.min(d);
        }
    }
    least
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    /// `box_distance_bound` before its cross-edge axes were written out: `e_i × r_j` by
    /// nalgebra's `cross`.
    fn box_distance_bound_by_cross(a: &Obb, a_world: &Pose, b: &Obb, b_world: &Pose) -> f64 {
        let d = b_world.translation - a_world.translation;
        let spheres = d.norm() - a.bounding_radius() - b.bounding_radius();
        let r = a_world.rotation.transpose() * b_world.rotation;
        let t = a_world.rotation.transpose() * d;
        let (ha, hb) = (&a.half_extents, &b.half_extents);
        let abs_r = r.abs();
        let mut gap = spheres;
        for i in 0..3 {
            let extent = ha[i] + hb[0] * abs_r[(i, 0)] + hb[1] * abs_r[(i, 1)] + hb[2] * abs_r[(i, 2)];
            gap = gap.max(t[i].abs() - extent);
        }
        for j in 0..3 {
            let along = t[0] * r[(0, j)] + t[1] * r[(1, j)] + t[2] * r[(2, j)];
            let extent = ha[0] * abs_r[(0, j)] + ha[1] * abs_r[(1, j)] + ha[2] * abs_r[(2, j)] + hb[j];
            gap = gap.max(along.abs() - extent);
        }
        for i in 0..3 {
            for j in 0..3 {
                let axis = Vector3::<f64>::ith(i, 1.0).cross(&r.column(j).into_owned());
                let length = axis.norm();
                if length < EDGE_AXIS_MIN {
                    continue;
                }
                let extent_a = ha[0] * axis[0].abs() + ha[1] * axis[1].abs() + ha[2] * axis[2].abs();
                let extent_b: f64 = (0..3).map(|l| hb[l] * axis.dot(&r.column(l)).abs()).sum();
                gap = gap.max((axis.dot(&t).abs() - extent_a - extent_b) / length);
            }
        }
        gap
    }

    fn random_rotation(rng: &mut SmallRng) -> Matrix3<f64> {
        match rng.random_range(0..4) {
            // Axis-aligned (entries exactly 0 and ±1: where the signs of zeros differ).
            0 => Matrix3::identity(),
            1 => Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            // About one axis (parallel edges), or any.
            2 => ps_model::math::axis_angle_matrix(&Vector3::z(), rng.random_range(-3.2..3.2)),
            _ => ps_model::math::rpy_to_matrix(std::array::from_fn(|_| rng.random_range(-3.2..3.2))),
        }
    }

    /// The written-out cross-edge axes give the bound `cross` gave, to the bit, on random boxes
    /// (axis-aligned, turned about one axis, any), apart, near and overlapping.
    #[test]
    fn box_bound_is_the_cross_product_form_to_the_bit() {
        let mut rng = SmallRng::seed_from_u64(21);
        let mut edges = 0;
        for _ in 0..100_000 {
            let obb =
                |rng: &mut SmallRng| Obb::new(Pose::IDENTITY, Vector3::from_fn(|_, _| rng.random_range(0.01..0.4)));
            let (a, b) = (obb(&mut rng), obb(&mut rng));
            let a_world = Pose::new(
                random_rotation(&mut rng),
                Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)),
            );
            let b_world = Pose::new(
                random_rotation(&mut rng),
                Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)),
            );
            let want = box_distance_bound_by_cross(&a, &a_world, &b, &b_world);
            // No early exits: every axis tested.
            let got = box_distance_bound(&a, &a_world, &b, &b_world, f64::INFINITY, f64::INFINITY);
            assert_eq!(got.to_bits(), want.to_bits(), "{got} {want}");
            edges += (want > box_distance_bound(&a, &a_world, &b, &b_world, f64::INFINITY, f64::NEG_INFINITY)) as usize;
        }
        // The edge axes decided some cases.
        assert!(edges > 100, "{edges}");
    }

    /// `travel_rows` (six joints: running sums in registers; other joint counts: one flat loop)
    /// gives the bits of adding each row's steps to the row before, on random joint paths with
    /// repeated samples, signed zeros and jumps.
    #[test]
    fn travel_rows_are_the_row_by_row_sums_to_the_bit() {
        let mut rng = SmallRng::seed_from_u64(23);
        for _ in 0..500 {
            let dof = [SIX_JOINTS, 1, 3, 7][rng.random_range(0..4)];
            let samples = rng.random_range(0..200);
            let mut q = vec![0.0; samples * dof];
            for k in 0..samples {
                for j in 0..dof {
                    q[k * dof + j] = match rng.random_range(0..6) {
                        0 if k > 0 => q[(k - 1) * dof + j],
                        1 => [0.0, -0.0][rng.random_range(0..2)],
                        2 => rng.random_range(-10.0..10.0),
                        _ => (k as f64) * 1e-3 + rng.random_range(-1e-4..1e-4),
                    };
                }
            }
            let mut want = vec![0.0; samples * dof];
            for k in 1..samples {
                for j in 0..dof {
                    want[k * dof + j] = want[(k - 1) * dof + j] + (q[k * dof + j] - q[(k - 1) * dof + j]).abs();
                }
            }
            // Left over from a longer path: replaced, not added to.
            let mut got = vec![1.0; 7];
            travel_rows(&q, dof, &mut got);
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
    }

    /// `clear_end` with six joints (rows looked up once) finds what the general margin's search
    /// and a scan sample by sample find, on random travel tables, levers, slacks and guesses.
    #[test]
    fn six_joint_clear_end_is_the_margin_search() {
        let mut rng = SmallRng::seed_from_u64(22);
        for _ in 0..2_000 {
            let (dof, samples, items) = (SIX_JOINTS, rng.random_range(2..300), 3);
            let mut travel = vec![0.0; samples * dof];
            for k in 1..samples {
                for j in 0..dof {
                    let step = if rng.random_bool(0.2) {
                        0.0
                    } else {
                        rng.random_range(0.0..0.01)
                    };
                    travel[k * dof + j] = travel[(k - 1) * dof + j] + step;
                }
            }
            let sweep = SweepData {
                levers: (0..items * dof).map(|_| rng.random_range(0.0..1.5)).collect(),
                travel,
                dof,
                samples,
                ..SweepData::default()
            };
            let p = rng.random_range(0..items);
            let anchor = rng.random_range(0..samples);
            let slack = rng.random_range(1e-6..0.2);
            let guess = rng.random_range(0..samples + 10);
            let general = sweep.clear_end_by(anchor, guess, |to| sweep.travel_margin(p, anchor, to) < slack);
            let scan = (anchor..samples)
                .take_while(|&to| sweep.travel_margin(p, anchor, to) < slack)
                .last()
                .map_or(anchor, |to| to + 1);
            assert_eq!(sweep.clear_end(p, anchor, slack, guess), general);
            assert_eq!(general, scan);
        }
    }
}
