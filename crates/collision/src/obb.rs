//! Oriented bounding boxes: fitted exactly around a body's convex shapes (support functions), and
//! tested for overlap with the separating-axis test of parry's cuboid-cuboid query.

use crate::model::MARGIN_SLACK_M;
use crate::shape::{support_extent, to_parry, PlacedShape};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use parry3d_f64::math::{Pose as PPose, Vector as PVec};
use parry3d_f64::shape::Cuboid;
use ps_model::Pose;

/// A box in a body frame: `box_in_body` places its centre and axes, `half_extents` its size (m).
#[derive(Clone, Debug, PartialEq)]
pub struct Obb {
    pub box_in_body: Pose,
    pub half_extents: Vector3<f64>,
    /// `half_extents.norm()` (m), computed once: the sphere tests read it per pair.
    bounding_radius_m: f64,
}

impl Obb {
    /// The box at `box_in_body` with half sizes `half_extents` (m).
    pub fn new(box_in_body: Pose, half_extents: Vector3<f64>) -> Obb {
        Obb {
            box_in_body,
            half_extents,
            bounding_radius_m: half_extents.norm(),
        }
    }

    /// Radius (m) of the sphere around the box centre that holds the box.
    #[inline]
    pub fn bounding_radius(&self) -> f64 {
        self.bounding_radius_m
    }

    pub fn volume(&self) -> f64 {
        8.0 * self.half_extents.x * self.half_extents.y * self.half_extents.z
    }

    /// Lowest z (in the frame `body_in_world` maps to) of the box.
    #[inline]
    pub fn min_z(&self, box_in_world: &Pose) -> f64 {
        let r = &box_in_world.rotation;
        let h = &self.half_extents;
        box_in_world.translation.z - (r[(2, 0)].abs() * h.x + r[(2, 1)].abs() * h.y + r[(2, 2)].abs() * h.z)
    }

    /// The cuboid inflated by `margin` on every side.
    pub fn cuboid(&self, margin: f64) -> Cuboid {
        let h = self.half_extents.add_scalar(margin);
        Cuboid::new(PVec::new(h.x, h.y, h.z))
    }
}

/// The tightest box over a few candidate orientations (body axes, each shape's axes, principal
/// axes of the shapes' support points), each sized exactly by support functions.
pub fn fit(shapes: &[PlacedShape]) -> Option<Obb> {
    if shapes.is_empty() {
        return None;
    }
    let mut candidates: Vec<Matrix3<f64>> = vec![Matrix3::identity()];
    candidates.extend(shapes.iter().map(|s| s.shape_in_body.rotation));
    // Principal axes of support points in 26 directions per shape.
    let mut pts = Vec::new();
    for s in shapes {
        for x in -1..=1 {
            for y in -1..=1 {
                for z in -1..=1 {
                    if (x, y, z) == (0, 0, 0) {
                        continue;
                    }
                    let d = Vector3::new(x as f64, y as f64, z as f64).normalize();
                    let sm = s.shape.as_support_map().expect("convex");
                    let local = s.shape_in_body.rotation.transpose() * d;
                    let p = sm.local_support_point(PVec::new(local.x, local.y, local.z));
                    pts.push(s.shape_in_body.transform_point(&Vector3::new(p.x, p.y, p.z)));
                }
            }
        }
    }
    let mean = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<Matrix3<f64>>();
    let eig = SymmetricEigen::new(cov).eigenvectors;
    let mut pca = eig;
    if pca.determinant() < 0.0 {
        pca.set_column(2, &(-pca.column(2)));
    }
    candidates.push(pca);
    candidates
        .into_iter()
        .map(|r| {
            let mut lo = Vector3::zeros();
            let mut hi = Vector3::zeros();
            for k in 0..3 {
                let axis = r.column(k).into_owned();
                hi[k] = shapes
                    .iter()
                    .map(|s| support_extent(s, &axis))
                    .fold(f64::NEG_INFINITY, f64::max);
                lo[k] = -shapes
                    .iter()
                    .map(|s| support_extent(s, &-axis))
                    .fold(f64::NEG_INFINITY, f64::max);
            }
            let centre_local = (lo + hi) * 0.5;
            Obb::new(Pose::new(r, r * centre_local), (hi - lo) * 0.5)
        })
        .min_by(|a, b| a.volume().total_cmp(&b.volume()))
}

/// True when the bounding spheres of the two boxes (centres `a_centre`, `b_centre` in the world),
/// inflated by `margin` each, are apart: the boxes cannot overlap.
#[inline]
pub fn spheres_apart(a: &Obb, a_centre: &Vector3<f64>, b: &Obb, b_centre: &Vector3<f64>, margin: f64) -> bool {
    let r = a.bounding_radius() + b.bounding_radius() + 2.0 * margin;
    (a_centre - b_centre).norm_squared() > r * r
}

/// Above `√3` (the largest 1-norm of a unit vector in 3-D): inflating a box by `m` on every
/// side lengthens its extent along any unit axis by at most this times `m`.
const INFLATION_PER_MARGIN: f64 = 1.732_050_807_568_877_4;

/// True when the two boxes (box frames `a_world`, `b_world` in the world), each inflated by
/// `margin`, are apart by more than rounding along one of the separating-axis test's axes
/// ([`crate::sweep::box_distance_bound`]'s face or cross-edge gaps beyond both inflations,
/// `INFLATION_PER_MARGIN * margin` each, plus [`MARGIN_SLACK_M`]): [`sat_overlap`] then finds
/// them apart too (its axes include that one, and its rounding is far below the slack), for a
/// fraction of its cost.
#[inline]
pub fn surely_apart(a: &Obb, a_world: &Pose, b: &Obb, b_world: &Pose, margin: f64) -> bool {
    let needed = 2.0 * INFLATION_PER_MARGIN * margin + MARGIN_SLACK_M;
    // No early answer from the bounding spheres; where `spheres_apart` did not separate the
    // boxes (the caller's case), the spheres' gap is within 2 margin < `needed`, so a result
    // above `needed` is a gap along one of the SAT's own axes.
    crate::sweep::box_distance_bound(a, a_world, b, b_world, f64::INFINITY, needed) > needed
}

/// True when the two boxes (box frames `a_pose`, `b_pose` in the world, parry form), each
/// inflated by `margin`, overlap: the separating-axis test on 15 axes.
#[inline]
pub fn sat_overlap(a: &Obb, a_pose: &PPose, b: &Obb, b_pose: &PPose, margin: f64) -> bool {
    let pos12 = a_pose.inv_mul(b_pose);
    parry3d_f64::query::details::intersection_test_cuboid_cuboid(&pos12, &a.cuboid(margin), &b.cuboid(margin))
}

/// Both stages of the box test: [`spheres_apart`], then [`sat_overlap`].
#[inline]
pub fn overlap(a: &Obb, a_world: &Pose, b: &Obb, b_world: &Pose, margin: f64) -> bool {
    !spheres_apart(a, &a_world.translation, b, &b_world.translation, margin)
        && sat_overlap(a, &to_parry(a_world), b, &to_parry(b_world), margin)
}

/// The box frame in the world, in parry's form, for [`overlap`].
#[inline]
pub fn posed(obb: &Obb, body_in_world: &Pose) -> PPose {
    to_parry(&body_in_world.compose(&obb.box_in_body))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    /// Where [`surely_apart`] holds, [`sat_overlap`] finds the inflated boxes apart: random
    /// boxes and margins, axis-aligned, turned about one axis or any, apart, near (within a few
    /// margins: where the inflation along a tilted axis matters) and overlapping.
    #[test]
    fn surely_apart_implies_sat_apart() {
        let mut rng = SmallRng::seed_from_u64(31);
        let (mut skipped, mut near_misses) = (0, 0);
        for _ in 0..200_000 {
            let obb =
                |rng: &mut SmallRng| Obb::new(Pose::IDENTITY, Vector3::from_fn(|_, _| rng.random_range(0.01..0.4)));
            let rotation = |rng: &mut SmallRng| match rng.random_range(0..3) {
                0 => Matrix3::identity(),
                1 => ps_model::math::axis_angle_matrix(&Vector3::z(), rng.random_range(-3.2..3.2)),
                _ => ps_model::math::rpy_to_matrix(std::array::from_fn(|_| rng.random_range(-3.2..3.2))),
            };
            let (a, b) = (obb(&mut rng), obb(&mut rng));
            let a_world = Pose::new(rotation(&mut rng), Vector3::from_fn(|_, _| rng.random_range(-0.6..0.6)));
            let b_world = Pose::new(rotation(&mut rng), Vector3::from_fn(|_, _| rng.random_range(-0.6..0.6)));
            let margin = rng.random_range(0.0..0.05);
            let sat = sat_overlap(&a, &to_parry(&a_world), &b, &to_parry(&b_world), margin);
            if surely_apart(&a, &a_world, &b, &b_world, margin) {
                assert!(!sat, "{a:?} {a_world:?} {b:?} {b_world:?} {margin}");
                skipped += 1;
            } else if !sat {
                near_misses += 1;
            }
        }
        // Both outcomes of the pre-test were exercised.
        assert!(skipped > 10_000 && near_misses > 1_000, "{skipped} {near_misses}");
    }
}
