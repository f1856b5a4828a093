//! Rigid transforms as a rotation matrix plus a translation.
//!
//! A rotation matrix (not a quaternion) because the hot loops (FK, RNEA, collision) mostly
//! rotate vectors and compose frames, where a matrix is the cheapest form.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

/// A rigid transform `x_parent = rotation * x_child + translation`.
///
/// `Pose` named `a_in_b` maps coordinates in frame `a` to coordinates in frame `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    #[inline]
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self { rotation, translation }
    }

    #[inline]
    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation,
        }
    }

    /// URDF convention: `xyz` in metres, `rpy` in radians, fixed-axis roll (x), pitch (y), yaw (z),
    /// i.e. `R = Rz(yaw) * Ry(pitch) * Rx(roll)`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Self {
            rotation: rpy_to_matrix(rpy),
            translation: Vector3::new(xyz[0], xyz[1], xyz[2]),
        }
    }

    /// From a position and a unit quaternion (w, x, y, z).
    pub fn from_position_quaternion(p: [f64; 3], wxyz: [f64; 4]) -> Self {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]));
        Self {
            rotation: q.to_rotation_matrix().into_inner(),
            translation: Vector3::new(p[0], p[1], p[2]),
        }
    }

    /// `self * other`: if `self` is `b_in_a` and `other` is `c_in_b`, the result is `c_in_a`.
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    #[inline]
    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    #[inline]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    #[inline]
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    /// Unit quaternion (w, x, y, z) of the rotation, with w >= 0 so the output is unique.
    pub fn quaternion_wxyz(&self) -> [f64; 4] {
        let rot = nalgebra::Rotation3::from_matrix_unchecked(self.rotation);
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        [s * q.w, s * q.i, s * q.j, s * q.k]
    }

    /// Angle (rad) of the relative rotation between two poses.
    pub fn rotation_angle_to(&self, other: &Pose) -> f64 {
        let r = self.rotation.transpose() * other.rotation;
        let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
        // Not nalgebra's `Rotation3::angle`: its acos loses precision near 0 (1e-8 rad reads as
        // 0); atan2 of the skew part and the trace is exact at every angle.
        let skew = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
        (0.5 * skew.norm()).atan2(c)
    }

    pub fn is_finite(&self) -> bool {
        self.rotation.iter().all(|v| v.is_finite()) && self.translation.iter().all(|v| v.is_finite())
    }
}

/// `Rz(yaw) * Ry(pitch) * Rx(roll)` (URDF and ROS convention): nalgebra's Euler angles, which
/// apply roll, then pitch, then yaw about the fixed axes.
pub fn rpy_to_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).into_inner()
}

/// Rotation by `angle` (rad) about the unit vector `axis` (nalgebra's Rodrigues formula).
#[inline]
pub fn axis_angle_matrix(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Unit::new_unchecked(*axis), angle).into_inner()
}

/// Rotation about the unit vector `axis` by the angle whose sine and cosine are `s`, `c`.
/// Hand-written because FK already holds `sin q` and `cos q` (nalgebra's constructor takes the
/// angle and would compute them again); checked against nalgebra in the tests.
#[inline]
pub fn axis_sin_cos_matrix(axis: &Vector3<f64>, s: f64, c: f64) -> Matrix3<f64> {
    let t = 1.0 - c;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    Matrix3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

/// Skew-symmetric matrix with `skew(a) * b == a.cross(b)`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    a.cross_matrix()
}

/// Distance between two finite f64 in units in the last place: how many representable values
/// lie from `a` to `b`, counted through zero across signs (`+0.0` and `-0.0` are 0 apart). The
/// measure the tests of the vectorised and reordered computations bound their results by.
pub fn ulps(a: f64, b: f64) -> u64 {
    // The bit patterns ordered as the values are: negatives mirrored below zero.
    let key = |v: f64| {
        let bits = v.to_bits() as i64;
        if bits < 0 {
            i64::MIN - bits
        } else {
            bits
        }
    };
    key(a).abs_diff(key(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_matches_axis_angle_products() {
        let rpy = [0.3, -0.7, 1.9];
        let r = axis_angle_matrix(&Vector3::z(), rpy[2])
            * axis_angle_matrix(&Vector3::y(), rpy[1])
            * axis_angle_matrix(&Vector3::x(), rpy[0]);
        assert!((r - rpy_to_matrix(rpy)).norm() < 1e-15);
    }

    #[test]
    fn rpy_is_bit_identical_to_the_former_hand_written_formula() {
        for rpy in [[0.3f64, -0.7, 1.9], [3.1, 1.5, -2.9], [1e-9, -1e-12, 4.0]] {
            let (sr, cr) = rpy[0].sin_cos();
            let (sp, cp) = rpy[1].sin_cos();
            let (sy, cy) = rpy[2].sin_cos();
            let hand = Matrix3::new(
                cy * cp,
                cy * sp * sr - sy * cr,
                cy * sp * cr + sy * sr,
                sy * cp,
                sy * sp * sr + cy * cr,
                sy * sp * cr - cy * sr,
                -sp,
                cp * sr,
                cp * cr,
            );
            assert_eq!(rpy_to_matrix(rpy), hand);
        }
    }

    #[test]
    fn axis_sin_cos_matches_nalgebra() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for angle in [-3.0, -0.4, 1e-7, 0.9, 2.5] {
            let (s, c) = f64::sin_cos(angle);
            let ours = axis_sin_cos_matrix(&axis, s, c);
            assert!((ours - axis_angle_matrix(&axis, angle)).norm() < 1e-15, "{angle}");
        }
        assert_eq!(skew(&axis) * Vector3::x(), axis.cross(&Vector3::x()));
    }

    #[test]
    fn compose_inverse_is_identity() {
        let a = Pose::from_xyz_rpy([0.1, -0.2, 0.3], [0.4, 0.5, -0.6]);
        let i = a.compose(&a.inverse());
        assert!((i.rotation - Matrix3::identity()).norm() < 1e-15);
        assert!(i.translation.norm() < 1e-15);
    }

    #[test]
    fn quaternion_round_trip_and_angle() {
        let a = Pose::from_xyz_rpy([0.0; 3], [0.1, 0.2, 0.3]);
        let q = a.quaternion_wxyz();
        let b = Pose::from_position_quaternion([0.0; 3], q);
        assert!((a.rotation - b.rotation).norm() < 1e-14);
        let c = Pose::from_xyz_rpy([0.0; 3], [0.1, 0.2, 0.3 + 1e-7]);
        assert!((a.rotation_angle_to(&c) - 1e-7).abs() < 1e-13);
    }

    #[test]
    fn ulps_counts_representable_values_across_zero() {
        let one_up = f64::from_bits(1.0f64.to_bits() + 1);
        assert_eq!(ulps(1.0, 1.0), 0);
        assert_eq!(ulps(1.0, one_up), 1);
        assert_eq!(ulps(one_up, 1.0), 1);
        assert_eq!(ulps(0.0, -0.0), 0);
        let tiny = f64::from_bits(1);
        assert_eq!(ulps(-tiny, tiny), 2);
        assert_eq!(ulps(-1.0, 1.0), 2 * 1.0f64.to_bits());
        // Below 1.0 the spacing halves: 1 - 2^-53 is one step below 1.
        assert_eq!(ulps(1.0 - f64::EPSILON / 2.0, 1.0), 1);
    }
}
