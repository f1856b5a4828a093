//! Detailed collision shapes (parry3d-f64) built from the model's shape descriptions, and the
//! conversion between our nalgebra poses and parry's glam poses (done only here, at the boundary).

use parry3d_f64::math::{Mat3, Pose as PPose, Rotation, Vector as PVec};
use parry3d_f64::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder, SharedShape};
use ps_model::{CollisionSpec, InputError, Pose, ShapeSpec};

/// Our pose as parry's pose.
#[inline]
pub fn to_parry(p: &Pose) -> PPose {
    let r = &p.rotation;
    let m = Mat3::from_cols(
        PVec::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        PVec::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        PVec::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    PPose::from_parts(
        PVec::new(p.translation.x, p.translation.y, p.translation.z),
        Rotation::from_mat3(&m).normalize(),
    )
}

#[inline]
pub fn to_parry_vec(v: &nalgebra::Vector3<f64>) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

#[inline]
pub fn from_parry_vec(v: PVec) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(v.x, v.y, v.z)
}

/// A convex shape placed in a body frame.
#[derive(Clone)]
pub struct PlacedShape {
    pub shape: SharedShape,
    /// Shape frame in the body frame.
    pub shape_in_body: Pose,
}

impl std::fmt::Debug for PlacedShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PlacedShape({:?})", self.shape.shape_type())
    }
}

/// Rotation taking parry's y-aligned cylinders and capsules to URDF's z-aligned ones.
fn y_to_z() -> Pose {
    Pose::from_xyz_rpy([0.0; 3], [std::f64::consts::FRAC_PI_2, 0.0, 0.0])
}

/// Builds the detailed shape; `owner` names the element in errors (meshes are read here).
pub fn build(spec: &CollisionSpec, owner: &str) -> Result<PlacedShape, InputError> {
    let (shape, local) = match &spec.shape {
        ShapeSpec::Box { size } => (
            SharedShape::new(Cuboid::new(PVec::new(size.x, size.y, size.z) * 0.5)),
            Pose::IDENTITY,
        ),
        ShapeSpec::Sphere { radius } => (SharedShape::new(Ball::new(*radius)), Pose::IDENTITY),
        ShapeSpec::Cylinder { radius, length } => (SharedShape::new(Cylinder::new(length * 0.5, *radius)), y_to_z()),
        ShapeSpec::Capsule { radius, length } => {
            (SharedShape::new(Capsule::new_z(length * 0.5, *radius)), Pose::IDENTITY)
        }
        ShapeSpec::Mesh { path, scale } => {
            let err =
                |problem: String| InputError::new(path, owner, problem, "give a readable binary or ASCII STL file");
            let mut f = std::fs::File::open(path).map_err(|e| err(format!("cannot open the mesh: {e}")))?;
            let mesh = stl_io::read_stl(&mut f).map_err(|e| err(format!("cannot read the mesh as STL: {e}")))?;
            let points: Vec<PVec> = mesh
                .vertices
                .iter()
                .map(|v| {
                    PVec::new(
                        v.0[0] as f64 * scale.x,
                        v.0[1] as f64 * scale.y,
                        v.0[2] as f64 * scale.z,
                    )
                })
                .collect();
            if points.iter().any(|p| !p.is_finite()) {
                return Err(err("the mesh has non-finite vertices".into()));
            }
            let hull = ConvexPolyhedron::from_convex_hull(&points).ok_or_else(|| {
                err(format!(
                    "the mesh's {} vertices span no volume (no convex hull)",
                    points.len()
                ))
            })?;
            (SharedShape::new(hull), Pose::IDENTITY)
        }
    };
    Ok(PlacedShape {
        shape,
        shape_in_body: spec.shape_in_body.compose(&local),
    })
}

/// Extent of a placed shape along the unit direction `dir` (body frame): max over the shape of
/// `x · dir`, exact for convex shapes (support function).
pub fn support_extent(s: &PlacedShape, dir: &nalgebra::Vector3<f64>) -> f64 {
    let local_dir = s.shape_in_body.rotation.transpose() * dir;
    let sm = s.shape.as_support_map().expect("every collision shape is convex");
    let p = from_parry_vec(sm.local_support_point(to_parry_vec(&local_dir)));
    s.shape_in_body.transform_point(&p).dot(dir)
}
