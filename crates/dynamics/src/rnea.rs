//! Recursive Newton-Euler inverse dynamics in body frames (Model/Data split: an immutable
//! [`DynamicsModel`], a mutable [`DynamicsData`] per thread, no allocation per call).
//!
//! Body `k`'s frame is its joint frame; velocities, accelerations and forces of body `k` are
//! expressed in it. Gravity enters as an upward acceleration of the base.

use crate::DynamicsError;
use nalgebra::{DMatrix, Matrix3, Vector3};
use ps_kinematics::fk::ChainJoint;
use ps_kinematics::Chain;
use ps_model::{Axis, Inertial, JointKind, Robot, Tool};

/// Standard gravity (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.81;

#[derive(Clone, Debug)]
pub(crate) struct BodyDyn {
    pub(crate) mass: f64,
    /// Centre of mass in the body frame.
    pub(crate) com: Vector3<f64>,
    /// Inertia about the centre of mass, body axes.
    pub(crate) inertia_com: Matrix3<f64>,
    /// The products of inertia are exact zeros (most URDF bodies): `inertia_com * v` is then
    /// the diagonal times `v`, the same bits (the skipped terms are exact zeros).
    pub(crate) diagonal: bool,
}

impl BodyDyn {
    /// `inertia_com * v`.
    #[inline(always)]
    fn inertia_times(&self, v: &Vector3<f64>) -> Vector3<f64> {
        if self.diagonal {
            let i = &self.inertia_com;
            Vector3::new(i[(0, 0)] * v.x, i[(1, 1)] * v.y, i[(2, 2)] * v.z)
        } else {
            self.inertia_com * v
        }
    }

    /// Newton-Euler about the body origin for angular velocity `w`, angular acceleration `dw` and
    /// origin acceleration `a` (body frame): `F = m a_c`, `N = I_c dw + w x I_c w + c x F`.
    #[inline(always)]
    fn wrench(&self, w: &Vector3<f64>, dw: &Vector3<f64>, a: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let a_com = a + dw.cross(&self.com) + w.cross(&w.cross(&self.com));
        let f = a_com * self.mass;
        let nn = self.inertia_times(dw) + w.cross(&self.inertia_times(w)) + self.com.cross(&f);
        (f, nn)
    }
}

/// What inverse dynamics needs of a robot (plus tool), immutable and shared by threads.
#[derive(Clone, Debug)]
pub struct DynamicsModel {
    pub chain: Chain,
    pub(crate) bodies: Vec<BodyDyn>,
    pub(crate) axes: Vec<Vector3<f64>>,
    pub(crate) kinds: Vec<JointKind>,
    /// How each joint is evaluated, decided once here rather than at every call.
    pub(crate) frames: Vec<JointFrame>,
    /// Gravity vector in the base frame (m/s²); default (0, 0, -9.81).
    pub gravity_in_base: Vector3<f64>,
}

/// What a joint's transform is made of, decided when the model is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum JointFrame {
    /// A revolute joint about the x (y, z) axis of a frame whose origin rotation is the
    /// identity (every joint of the bundled robots): the rotation is
    /// applied with two products per component instead of a 3x3 product and the joint axis
    /// enters as one component, the same numbers bit for bit, since the general form's other
    /// terms are products with exact zeros and ones.
    RevoluteX,
    RevoluteY,
    RevoluteZ,
    /// Anything else (an origin rotation, a general axis, a prismatic joint): the 3x3 product.
    General,
}

/// `R v` for the rotation about principal axis `A` (0 = x, 1 = y, 2 = z) by the angle of sine
/// `s`, cosine `c`: a
/// child-frame vector in the parent frame.
#[inline(always)]
fn rotate<const A: usize>(s: f64, c: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (j, l) = ((A + 1) % 3, (A + 2) % 3);
    let mut r = *v;
    r[j] = c * v[j] - s * v[l];
    r[l] = s * v[j] + c * v[l];
    r
}

/// `Rᵀ v` for the rotation of [`rotate`]: a parent-frame vector in the child frame.
#[inline(always)]
fn rotate_back<const A: usize>(s: f64, c: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (j, l) = ((A + 1) % 3, (A + 2) % 3);
    let mut r = *v;
    r[j] = c * v[j] + s * v[l];
    r[l] = c * v[l] - s * v[j];
    r
}

/// One body's velocity, angular acceleration and origin acceleration (own frame).
pub(crate) type Motion = (Vector3<f64>, Vector3<f64>, Vector3<f64>);

/// The forward step of a [`JointFrame::RevoluteX`]/`Y`/`Z` joint (`A` its axis): the parent's
/// motion `(w0, dw0, a0)` carried over the joint origin `p` into the child frame, plus the joint
/// rate `qd` and acceleration `qdd`. The same operations as [`forward_general`], less the terms
/// that are products with exact zeros.
#[inline(always)]
fn forward_principal<const A: usize>(
    (s, c): (f64, f64),
    p: &Vector3<f64>,
    (w0, dw0, a0): &Motion,
    qd: f64,
    qdd: f64,
) -> Motion {
    let (j, l) = ((A + 1) % 3, (A + 2) % 3);
    let a = rotate_back::<A>(s, c, &(a0 + dw0.cross(p) + w0.cross(&w0.cross(p))));
    let w_in = rotate_back::<A>(s, c, w0);
    let dw_in = rotate_back::<A>(s, c, dw0);
    let mut w = w_in;
    w[A] += qd;
    // dw_in + z qdd + w_in x (z qd), with w_in x e_A = w_in[l] e_j - w_in[j] e_l.
    let mut dw = dw_in;
    dw[A] += qdd;
    dw[j] += w_in[l] * qd;
    dw[l] -= w_in[j] * qd;
    (w, dw, a)
}

/// The forward step of any joint, with its rotation `r` and origin `p` in the parent at this `q`.
#[inline(always)]
pub(crate) fn forward_general(
    r: &Matrix3<f64>,
    p: &Vector3<f64>,
    kind: JointKind,
    z: &Vector3<f64>,
    (w0, dw0, a0): &Motion,
    qd: f64,
    qdd: f64,
) -> Motion {
    let rt = r.transpose();
    let a_origin = rt * (a0 + dw0.cross(p) + w0.cross(&w0.cross(p)));
    let w_in = rt * w0;
    let dw_in = rt * dw0;
    match kind {
        JointKind::Revolute => {
            let w = w_in + z * qd;
            (w, dw_in + z * qdd + w_in.cross(&(z * qd)), a_origin)
        }
        JointKind::Prismatic => (w_in, dw_in, a_origin + w_in.cross(&(z * qd)) * 2.0 + z * qdd),
    }
}

/// Per-thread scratch for [`rnea`] and friends.
#[derive(Clone, Debug)]
pub struct DynamicsData {
    /// Sine and cosine of joint k's angle (index k-1), for its [`JointFrame::RevoluteX`]/`Y`/`Z`.
    sin_cos: Vec<(f64, f64)>,
    /// Rotation of body k in body k-1 (index k-1), for its [`JointFrame::General`] only.
    rotation: Vec<Matrix3<f64>>,
    /// Origin of body k in body k-1 (index k-1).
    translation: Vec<Vector3<f64>>,
    omega: Vec<Vector3<f64>>,
    domega: Vec<Vector3<f64>>,
    /// Linear acceleration of the body frame origin (gravity included).
    acc: Vec<Vector3<f64>>,
    zero: Vec<f64>,
    unit: Vec<f64>,
    column: Vec<f64>,
}

impl DynamicsModel {
    /// The robot's bodies, with the tool's mass properties attached to the last body.
    pub fn new(robot: &Robot, tool: Option<&Tool>) -> DynamicsModel {
        let n = robot.dof();
        let bodies = (1..=n)
            .map(|k| {
                let mut inertial = robot.bodies[k].inertial;
                if k == n {
                    if let Some(t) = tool.filter(|t| t.inertial.mass > 0.0) {
                        inertial = inertial.combined(&t.inertial.transformed(&robot.tip_in_last_body));
                    }
                }
                body_dyn(&inertial)
            })
            .collect();
        let chain = Chain::new(robot);
        let frames = chain.joints.iter().map(joint_frame).collect();
        DynamicsModel {
            chain,
            bodies,
            axes: robot.joints.iter().map(|j| j.axis.vector()).collect(),
            kinds: robot.joints.iter().map(|j| j.kind).collect(),
            frames,
            gravity_in_base: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
        }
    }

    /// `R v` for joint `k`'s (1-based) rotation `R` at the state in `data`: a vector of body `k`
    /// in body `k - 1`.
    #[inline(always)]
    fn to_parent(&self, data: &DynamicsData, k: usize, v: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = data.sin_cos[k - 1];
        match self.frames[k - 1] {
            JointFrame::RevoluteX => rotate::<0>(s, c, v),
            JointFrame::RevoluteY => rotate::<1>(s, c, v),
            JointFrame::RevoluteZ => rotate::<2>(s, c, v),
            JointFrame::General => data.rotation[k - 1] * v,
        }
    }

    #[inline]
    pub fn dof(&self) -> usize {
        self.axes.len()
    }

    /// Mass properties of moving body `k` (1-based) as used here (tool included on the last).
    pub fn body_inertial(&self, k: usize) -> Inertial {
        let b = &self.bodies[k - 1];
        Inertial {
            mass: b.mass,
            com: b.com,
            inertia_com: b.inertia_com,
        }
    }

    pub fn new_data(&self) -> DynamicsData {
        let n = self.dof();
        DynamicsData {
            sin_cos: vec![(0.0, 1.0); n],
            rotation: vec![Matrix3::identity(); n],
            translation: vec![Vector3::zeros(); n],
            omega: vec![Vector3::zeros(); n + 1],
            domega: vec![Vector3::zeros(); n + 1],
            acc: vec![Vector3::zeros(); n + 1],
            zero: vec![0.0; n],
            unit: vec![0.0; n],
            column: vec![0.0; n],
        }
    }
}

fn joint_frame(j: &ChainJoint) -> JointFrame {
    // Exactly the identity: then `rotate_local` builds a matrix of c, ±s, 0 and 1 only.
    if j.kind != JointKind::Revolute || j.origin.rotation != Matrix3::identity() {
        return JointFrame::General;
    }
    match j.axis {
        Axis::X => JointFrame::RevoluteX,
        Axis::Y => JointFrame::RevoluteY,
        Axis::Z => JointFrame::RevoluteZ,
        Axis::General(_) => JointFrame::General,
    }
}

fn body_dyn(i: &Inertial) -> BodyDyn {
    BodyDyn {
        mass: i.mass,
        com: i.com,
        inertia_com: i.inertia_com,
        diagonal: [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]
            .iter()
            .all(|&ij| i.inertia_com[ij] == 0.0),
    }
}

/// Checks that every `(name, length)` is `dof` long, else names the first that is not.
pub(crate) fn check_lengths(dof: usize, slices: &[(&str, usize)]) -> Result<(), DynamicsError> {
    match slices.iter().find(|(_, len)| *len != dof) {
        None => Ok(()),
        Some((name, len)) => Err(DynamicsError::Shape(format!(
            "{name} has {len} values, the model {dof} joints"
        ))),
    }
}

/// Joint torques (N·m, or N for prismatic joints) for joint positions `q`, velocities `qd` and
/// accelerations `qdd`, gravity and the tool included; friction and motor inertia excluded.
/// [`DynamicsError::Shape`] when a slice is not `model.dof()` long or `data` is another model's.
#[inline]
pub fn rnea(
    model: &DynamicsModel,
    data: &mut DynamicsData,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    tau: &mut [f64],
) -> Result<(), DynamicsError> {
    rnea_with_gravity(model, data, q, qd, qdd, &model.gravity_in_base, tau)
}

/// Gravity torques alone, g(q).
pub fn gravity_torques(
    model: &DynamicsModel,
    data: &mut DynamicsData,
    q: &[f64],
    tau: &mut [f64],
) -> Result<(), DynamicsError> {
    let zero = std::mem::take(&mut data.zero);
    let result = rnea_with_gravity(model, data, q, &zero, &zero, &model.gravity_in_base, tau);
    data.zero = zero;
    result
}

/// Joint-space mass matrix M(q) (n x n), one RNEA column per joint (qd = 0, no gravity).
pub fn mass_matrix(
    model: &DynamicsModel,
    data: &mut DynamicsData,
    q: &[f64],
    m: &mut DMatrix<f64>,
) -> Result<(), DynamicsError> {
    let n = model.dof();
    check_lengths(
        n,
        &[
            ("q", q.len()),
            ("the mass matrix's rows", m.nrows()),
            ("the mass matrix's columns", m.ncols()),
        ],
    )?;
    let zero = std::mem::take(&mut data.zero);
    let mut unit = std::mem::take(&mut data.unit);
    let mut column = std::mem::take(&mut data.column);
    let mut result = Ok(());
    for j in 0..n {
        unit.iter_mut().for_each(|v| *v = 0.0);
        unit[j] = 1.0;
        result = rnea_with_gravity(model, data, q, &zero, &unit, &Vector3::zeros(), &mut column);
        if result.is_err() {
            break;
        }
        for i in 0..n {
            m[(i, j)] = column[i];
        }
    }
    data.zero = zero;
    data.unit = unit;
    data.column = column;
    result
}

/// One rigid body of [`rnea_parts`]: its mass properties in the frame of moving body `body`
/// (1-based).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyPart {
    pub body: usize,
    pub inertial: Inertial,
}

/// Joint torques of each part alone, `tau_parts[j][i]` for joint `i` when only part `j` has
/// mass (gravity included): inverse dynamics is linear in the inertial parameters, so the
/// torque of the robot with part `j`'s mass properties scaled by `s_j` is `Σ_j s_j tau_parts[j]`.
/// One forward pass for all parts, then each part's wrench carried to the base: the same
/// arithmetic as [`rnea`] of a model with only that part's mass, cheaper than one RNEA per part.
/// [`DynamicsError::Shape`] on a slice of the wrong length or a part outside the chain.
pub fn rnea_parts(
    model: &DynamicsModel,
    data: &mut DynamicsData,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    parts: &[BodyPart],
    tau_parts: &mut [Vec<f64>],
) -> Result<(), DynamicsError> {
    let n = model.dof();
    if tau_parts.len() != parts.len() {
        return Err(DynamicsError::Shape(format!(
            "{} torque rows for {} parts",
            tau_parts.len(),
            parts.len()
        )));
    }
    for (j, (part, tau)) in parts.iter().zip(tau_parts.iter()).enumerate() {
        if part.body == 0 || part.body > n {
            return Err(DynamicsError::Shape(format!(
                "part {j} is on body {}, the chain has bodies 1 to {n}",
                part.body
            )));
        }
        check_lengths(n, &[("a part's torque row", tau.len())])?;
    }
    forward_pass(model, data, q, qd, qdd, &model.gravity_in_base)?;
    for (part, tau) in parts.iter().zip(tau_parts.iter_mut()) {
        let b = body_dyn(&part.inertial);
        let k = part.body;
        let (mut f, mut nn) = b.wrench(&data.omega[k], &data.domega[k], &data.acc[k]);
        tau[k..].iter_mut().for_each(|t| *t = 0.0);
        for j in (1..=k).rev() {
            if j < k {
                // Body j+1 in body j.
                let f_c = model.to_parent(data, j + 1, &f);
                nn = model.to_parent(data, j + 1, &nn) + data.translation[j].cross(&f_c);
                f = f_c;
            }
            tau[j - 1] = joint_torque(model, j, &f, &nn);
        }
    }
    Ok(())
}

/// The torque (revolute) or force (prismatic) joint `k` (1-based) transmits when the wrench on
/// body `k` about its origin is (`f`, `nn`).
#[inline(always)]
fn joint_torque(model: &DynamicsModel, k: usize, f: &Vector3<f64>, nn: &Vector3<f64>) -> f64 {
    match model.frames[k - 1] {
        JointFrame::RevoluteX => nn[0],
        JointFrame::RevoluteY => nn[1],
        JointFrame::RevoluteZ => nn[2],
        JointFrame::General => {
            let z = &model.axes[k - 1];
            match model.kinds[k - 1] {
                JointKind::Revolute => nn.dot(z),
                JointKind::Prismatic => f.dot(z),
            }
        }
    }
}

/// Velocities and accelerations of every body (gravity as an upward base acceleration) into
/// `data`, and each body's joint transform.
fn forward_pass(
    model: &DynamicsModel,
    data: &mut DynamicsData,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    gravity_in_base: &Vector3<f64>,
) -> Result<(), DynamicsError> {
    let n = model.dof();
    check_lengths(
        n,
        &[
            ("q", q.len()),
            ("qd", qd.len()),
            ("qdd", qdd.len()),
            (
                "the scratch data (made by another model)",
                data.omega.len().saturating_sub(1),
            ),
        ],
    )?;
    let mut parent: Motion = (Vector3::zeros(), Vector3::zeros(), -gravity_in_base);
    data.omega[0] = parent.0;
    data.domega[0] = parent.1;
    data.acc[0] = parent.2;
    for k in 1..=n {
        let (q_k, qd_k, qdd_k) = (q[k - 1], qd[k - 1], qdd[k - 1]);
        let frame = model.frames[k - 1];
        let motion = if frame == JointFrame::General {
            let x = model.chain.joint_transform(k, q_k);
            data.rotation[k - 1] = x.rotation;
            data.translation[k - 1] = x.translation;
            let (kind, z) = (model.kinds[k - 1], &model.axes[k - 1]);
            forward_general(&x.rotation, &x.translation, kind, z, &parent, qd_k, qdd_k)
        } else {
            let sc = q_k.sin_cos();
            let p = &model.chain.joints[k - 1].origin.translation;
            data.sin_cos[k - 1] = sc;
            data.translation[k - 1] = *p;
            match frame {
                JointFrame::RevoluteX => forward_principal::<0>(sc, p, &parent, qd_k, qdd_k),
                JointFrame::RevoluteY => forward_principal::<1>(sc, p, &parent, qd_k, qdd_k),
                _ => forward_principal::<2>(sc, p, &parent, qd_k, qdd_k),
            }
        };
        data.omega[k] = motion.0;
        data.domega[k] = motion.1;
        data.acc[k] = motion.2;
        parent = motion;
    }
    Ok(())
}

/// RNEA with an explicit gravity vector (base frame).
pub fn rnea_with_gravity(
    model: &DynamicsModel,
    data: &mut DynamicsData,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    gravity_in_base: &Vector3<f64>,
    tau: &mut [f64],
) -> Result<(), DynamicsError> {
    let n = model.dof();
    forward_pass(model, data, q, qd, qdd, gravity_in_base)?;
    check_lengths(n, &[("tau", tau.len())])?;
    // Backward pass: each body's own wrench plus its child's (about each body origin).
    let mut f_child = Vector3::zeros();
    let mut n_child = Vector3::zeros();
    for k in (1..=n).rev() {
        let (mut f, mut nn) = model.bodies[k - 1].wrench(&data.omega[k], &data.domega[k], &data.acc[k]);
        if k < n {
            // Body k+1 in body k.
            let f_c = model.to_parent(data, k + 1, &f_child);
            f += f_c;
            nn += model.to_parent(data, k + 1, &n_child) + data.translation[k].cross(&f_c);
        }
        tau[k - 1] = joint_torque(model, k, &f, &nn);
        f_child = f;
        n_child = nn;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ps_model::{load_urdf, UrdfOptions};
    use rand::{rngs::SmallRng, Rng, SeedableRng};
    use std::path::Path;

    fn bundled() -> Robot {
        let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf");
        load_urdf(&urdf, &UrdfOptions::default()).unwrap()
    }

    /// The same model with every joint on the 3x3-product path (the code before the principal-axis
    /// specialisation).
    fn all_general(model: &DynamicsModel) -> DynamicsModel {
        let mut general = model.clone();
        general.frames.iter_mut().for_each(|f| *f = JointFrame::General);
        general.bodies.iter_mut().for_each(|b| b.diagonal = false);
        general
    }

    /// Torques, mass matrix and per-part torques of `a` and `b` at random states, which must be
    /// the very same numbers.
    fn assert_same_bits(a: &DynamicsModel, b: &DynamicsModel) {
        let n = a.dof();
        let (mut da, mut db) = (a.new_data(), b.new_data());
        let mut rng = SmallRng::seed_from_u64(14);
        let parts: Vec<BodyPart> = (1..=n)
            .map(|k| BodyPart {
                body: k,
                inertial: a.body_inertial(k),
            })
            .collect();
        for _ in 0..200 {
            let state: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (q, qd, qdd) = (&state[..n], &state[n..2 * n], &state[2 * n..]);
            let (mut ta, mut tb) = (vec![0.0; n], vec![0.0; n]);
            rnea(a, &mut da, q, qd, qdd, &mut ta).unwrap();
            rnea(b, &mut db, q, qd, qdd, &mut tb).unwrap();
            assert_eq!(ta, tb, "rnea at q {q:?} qd {qd:?} qdd {qdd:?}");
            let (mut ma, mut mb) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
            mass_matrix(a, &mut da, q, &mut ma).unwrap();
            mass_matrix(b, &mut db, q, &mut mb).unwrap();
            assert_eq!(ma, mb, "mass matrix at q {q:?}");
            let (mut pa, mut pb) = (vec![vec![0.0; n]; n], vec![vec![0.0; n]; n]);
            rnea_parts(a, &mut da, q, qd, qdd, &parts, &mut pa).unwrap();
            rnea_parts(b, &mut db, q, qd, qdd, &parts, &mut pb).unwrap();
            assert_eq!(pa, pb, "rnea_parts at q {q:?}");
        }
    }

    #[test]
    fn the_bundled_robot_takes_the_principal_axis_path_at_every_joint() {
        let model = DynamicsModel::new(&bundled(), Some(&Tool::bundled_default()));
        assert!(model.frames.iter().all(|f| *f != JointFrame::General));
        // Body 1 (link_1) has a product of inertia (ixz), bodies 2 to 5 none.
        let diagonal: Vec<bool> = model.bodies.iter().map(|b| b.diagonal).collect();
        assert_eq!(diagonal[..5], [false, true, true, true, true]);
    }

    #[test]
    fn the_principal_axis_path_gives_the_same_bits_as_the_3x3_product() {
        let model = DynamicsModel::new(&bundled(), Some(&Tool::bundled_default()));
        assert_same_bits(&model, &all_general(&model));
    }

    #[test]
    fn mixed_joints_give_the_same_bits_as_the_3x3_product() {
        // A joint with a rotated origin, one about a general axis, a prismatic one along a principal
        // axis and one along a general axis, beside principal revolute joints.
        let mut robot = bundled();
        let tilted = *nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.1).matrix();
        robot.joints[1].origin_in_parent.rotation = tilted;
        robot.joints[2].axis = Axis::from_unit(Vector3::new(0.0, -1.0, 0.0));
        robot.joints[3].kind = JointKind::Prismatic;
        robot.joints[5].kind = JointKind::Prismatic;
        robot.joints[5].axis = Axis::from_unit(Vector3::new(1.0, 2.0, 2.0) / 3.0);
        let model = DynamicsModel::new(&robot, Some(&Tool::bundled_default()));
        let principal: Vec<bool> = model.frames.iter().map(|f| *f != JointFrame::General).collect();
        assert_eq!(principal, [true, false, false, false, true, false]);
        assert_same_bits(&model, &all_general(&model));
    }
}
