//! Analytic inverse kinematics of ortho-parallel arms with a spherical wrist (OPW).
//!
//! The closed form is that of Brandstötter, Angerer and Hofbaur, "An analytical solution of the
//! inverse kinematics problem of industrial serial manipulators with an ortho-parallel basis and a
//! spherical wrist" (2014). Its FK, in the OPW frames, is
//! `Rz(t1) T(a1, b, c1) Ry(t2) T(0, 0, c2) Ry(t3) T(a2, 0, c3) Rz(t4) Ry(t5) Rz(t6) T(0, 0, c4)`.
//!
//! [`OpwSolver::from_chain`] derives the parameters, per-joint signs and offsets
//! (`t = sign * q + offset`), the OPW base frame and the tip correction from the URDF geometry at
//! `q = 0`, then verifies the derivation by comparing both FKs at random joint vectors. A robot
//! that fails is not OPW, and the numerical solver serves instead.

use crate::config::{Config, Elbow, Shoulder, Wrist};
use crate::fk::Chain;
use nalgebra::{Matrix3, Vector3};
use ps_model::{JointKind, Pose, Robot};
use std::f64::consts::PI;
use wide::{f64x2, f64x4};

const TWO_PI: f64 = 2.0 * PI;

/// The seven OPW lengths (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpwParameters {
    pub a1: f64,
    pub a2: f64,
    pub b: f64,
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
    pub c4: f64,
}

/// Which degenerate geometry a solution sits at (several can hold at once).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Singularity {
    /// Axes 4 and 6 aligned (t5 = 0 or pi): only t4 + t6 (or t4 - t6) is determined; t4 is taken
    /// from the seed.
    pub wrist: bool,
    /// Wrist centre on axis 1: t1 is free and taken from the seed.
    pub shoulder: bool,
    /// Arm fully stretched or folded: the two elbow branches coincide.
    pub elbow: bool,
}

impl Singularity {
    pub fn any(&self) -> bool {
        self.wrist || self.shoulder || self.elbow
    }
    pub fn describe(&self) -> String {
        let mut v = Vec::new();
        if self.wrist {
            v.push("wrist");
        }
        if self.shoulder {
            v.push("shoulder");
        }
        if self.elbow {
            v.push("elbow");
        }
        v.join("+")
    }
}

/// One IK solution: joint values (rad) within limits, its configuration, singularity flags.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    pub q: [f64; 6],
    pub config: Config,
    pub singularity: Singularity,
}

/// Up to eight solutions, in a fixed order (shoulder, elbow, wrist as in [`Config::index`]).
#[derive(Clone, Copy, Debug)]
pub struct IkSolutions {
    pub len: usize,
    pub items: [IkSolution; 8],
}

impl Default for IkSolutions {
    fn default() -> Self {
        IkSolutions {
            len: 0,
            items: [IkSolution {
                q: [0.0; 6],
                config: Config::from_index(0),
                singularity: Singularity::default(),
            }; 8],
        }
    }
}

impl IkSolutions {
    pub fn as_slice(&self) -> &[IkSolution] {
        &self.items[..self.len]
    }
}

/// Why one configuration has no solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkFailure {
    /// The pose is out of reach for this configuration.
    Unreachable,
    /// The solution exists but axis `axis` (0-based) at `value` (rad, nearest turn) violates its limit.
    JointLimit { axis: usize, value: f64 },
    /// The seed or the output slice is shorter than the robot's joint count.
    WrongLength { dof: usize, seed: usize, out: usize },
}

/// Why a robot is not treated as OPW.
#[derive(Clone, Debug, PartialEq)]
pub struct NotOpw(pub String);

/// Analytic IK for one OPW robot; immutable, shared by threads.
#[derive(Clone, Debug)]
pub struct OpwSolver {
    pub params: OpwParameters,
    /// `t_opw = sign * q + offset`
    pub sign: [f64; 6],
    pub offset: [f64; 6],
    /// OPW base frame in the robot base frame.
    pub opw_base_in_base: Pose,
    /// The URDF tip frame in the OPW flange frame.
    pub tip_in_opw_flange: Pose,
    pub lower: [f64; 6],
    pub upper: [f64; 6],
    /// `lower - LIMIT_TOL` and `upper + LIMIT_TOL` (rad or m): the limit tests' bounds, computed
    /// once instead of per solution.
    lower_with_tol: [f64; 6],
    upper_with_tol: [f64; 6],
    base_in_opw_base: Pose,
    opw_flange_in_tip: Pose,
    /// atan2(a2, c3) and sqrt(a2² + c3²)
    phi3: f64,
    k: f64,
    /// sin and cos of `phi3`: the sine and cosine of t3 come from those of the elbow angle by
    /// angle subtraction, not from a `sin_cos` of t2 + t3.
    sin_phi3: f64,
    cos_phi3: f64,
}

/// Tolerance on the derived geometry (m or unit-vector components).
const GEOMETRY_TOL: f64 = 1e-7;
/// Below this, sin(t5) counts as zero (wrist singular).
const WRIST_SINGULAR: f64 = 1e-10;
/// acos arguments within this of +-1 count as the stretched/folded elbow.
const ELBOW_SINGULAR: f64 = 1e-12;
/// acos arguments beyond +-(1 + this) are out of reach.
const REACH_TOL: f64 = 1e-10;
/// Squared distance (m²) of the wrist centre from axis 1 (less b²) below which the shoulder
/// counts as singular.
const SHOULDER_SINGULAR_RHO2: f64 = 1e-18;
/// Distances (m) from axis 2 to the wrist centre below which the arm has no solution.
const ARM_MIN_REACH: f64 = 1e-12;
/// Joint vectors at which the derived OPW model is checked against the URDF's FK, and their seed.
const OPW_CHECK_SAMPLES: usize = 64;
const OPW_CHECK_SEED: u64 = 0x9E37_79B9_7F4A_7C15;

impl OpwSolver {
    /// Derives the OPW model of `robot`, or says why it is not an OPW arm.
    pub fn from_robot(robot: &Robot) -> Result<OpwSolver, NotOpw> {
        Self::from_chain(&Chain::new(robot), robot)
    }

    pub fn from_chain(chain: &Chain, robot: &Robot) -> Result<OpwSolver, NotOpw> {
        if chain.dof() != 6 || robot.joints.iter().any(|j| j.kind != JointKind::Revolute) {
            return Err(NotOpw(format!(
                "OPW needs 6 revolute joints, the chain has {} joints",
                chain.dof()
            )));
        }
        let mut bodies = [Pose::IDENTITY; 7];
        chain
            .body_poses(&[0.0; 6], &mut bodies)
            .map_err(|e| NotOpw(e.to_string()))?;
        let p = |k: usize| bodies[k].translation;
        let u = |k: usize| bodies[k].rotation * chain.joints[k - 1].axis.vector();
        let z = u(1);
        let origin = p(1);
        let u2 = u(2);
        if u2.dot(&z).abs() > GEOMETRY_TOL {
            return Err(NotOpw("axis 2 is not perpendicular to axis 1".into()));
        }
        let mut y = u2.normalize();
        let mut x = y.cross(&z);
        let mut a1 = (p(2) - origin).dot(&x);
        if a1 < 0.0 {
            y = -y;
            x = -x;
            a1 = -a1;
        }
        let c1 = (p(2) - origin).dot(&z);
        let mut sign = [1.0; 6];
        let mut offset = [0.0; 6];
        sign[1] = u2.dot(&y).signum();
        let u3 = u(3);
        if u3.cross(&y).norm() > GEOMETRY_TOL {
            return Err(NotOpw("axes 2 and 3 are not parallel".into()));
        }
        sign[2] = u3.dot(&y).signum();
        let d23 = p(3) - p(2);
        let (dx, dz) = (d23.dot(&x), d23.dot(&z));
        let c2 = dx.hypot(dz);
        let t2_0 = dx.atan2(dz);
        offset[1] = t2_0;

        // Wrist centre: where axes 4 and 5 meet; axis 6 must pass through it too.
        let (u4, u5, u6) = (u(4), u(5), u(6));
        let w = closest_point_between_lines(&p(4), &u4, &p(5), &u5)
            .ok_or_else(|| NotOpw("axes 4 and 5 are parallel".into()))?;
        for (k, uk) in [(4, u4), (5, u5), (6, u6)] {
            let d = (w - p(k)) - uk * (w - p(k)).dot(&uk);
            if d.norm() > GEOMETRY_TOL {
                return Err(NotOpw(format!(
                    "axis {k} misses the wrist centre by {:.3e} m: no spherical wrist",
                    d.norm()
                )));
            }
        }
        if u4.dot(&y).abs() > GEOMETRY_TOL {
            return Err(NotOpw("axis 4 is not perpendicular to axis 3".into()));
        }
        if u5.dot(&u4).abs() > GEOMETRY_TOL || u6.dot(&u5).abs() > GEOMETRY_TOL {
            return Err(NotOpw("wrist axes are not mutually orthogonal in sequence".into()));
        }
        let mut e = w - p(3);
        e -= y * e.dot(&y);
        let mut d4 = u4;
        let mut c3 = e.dot(&d4);
        if c3 < 0.0 {
            d4 = -d4;
            sign[3] = -1.0;
            c3 = -c3;
        }
        let t23_0 = d4.dot(&x).atan2(d4.dot(&z));
        let xdir = x * t23_0.cos() - z * t23_0.sin();
        let a2 = e.dot(&xdir);
        offset[2] = t23_0 - t2_0;
        let b = (w - origin).dot(&y);

        let opw_rot = Matrix3::from_columns(&[x, y, z]);
        let opw_base_in_base = Pose::new(opw_rot, origin);
        let r0c = opw_rot * rot_y(t23_0);
        let u5l = r0c.transpose() * u5;
        let t4_0 = (-u5l.x).atan2(u5l.y);
        offset[3] = t4_0;
        let r4 = r0c * rot_z(t4_0);
        let tip0 = chain.tip_pose(&[0.0; 6]).map_err(|e| NotOpw(e.to_string()))?;
        let mut d6 = u6;
        let mut c4 = (tip0.translation - w).dot(&u6);
        if c4 < 0.0 {
            d6 = -d6;
            sign[5] = -1.0;
            c4 = -c4;
        }
        let u6l = r4.transpose() * d6;
        offset[4] = u6l.x.atan2(u6l.z);

        let params = OpwParameters {
            a1,
            a2,
            b,
            c1,
            c2,
            c3,
            c4,
        };
        let mut lower = [0.0; 6];
        let mut upper = [0.0; 6];
        for (i, j) in robot.joints.iter().enumerate() {
            lower[i] = j.lower;
            upper[i] = j.upper;
        }
        let mut solver = OpwSolver {
            params,
            sign,
            offset,
            opw_base_in_base,
            tip_in_opw_flange: Pose::IDENTITY,
            lower,
            upper,
            lower_with_tol: lower.map(|l| l - LIMIT_TOL),
            upper_with_tol: upper.map(|u| u + LIMIT_TOL),
            base_in_opw_base: opw_base_in_base.inverse(),
            opw_flange_in_tip: Pose::IDENTITY,
            phi3: a2.atan2(c3),
            k: a2.hypot(c3),
            sin_phi3: 0.0,
            cos_phi3: 1.0,
        };
        (solver.sin_phi3, solver.cos_phi3) = solver.phi3.sin_cos();
        let flange0 = solver.fk_opw(&solver.theta_of(&[0.0; 6]));
        solver.tip_in_opw_flange = flange0.inverse().compose(&solver.base_in_opw_base.compose(&tip0));
        solver.opw_flange_in_tip = solver.tip_in_opw_flange.inverse();

        // Verify: both FKs agree at pseudo-random joint vectors (seeded: deterministic).
        let mut rng = crate::sampling::seeded_rng(OPW_CHECK_SEED);
        for _ in 0..OPW_CHECK_SAMPLES {
            let mut q = [0.0; 6];
            crate::sampling::random_joints(&mut rng, &[-PI; 6], &[PI; 6], &mut q);
            let a = chain.tip_pose(&q).map_err(|e| NotOpw(e.to_string()))?;
            let b = solver.fk(&q);
            let dp = (a.translation - b.translation).norm();
            let dr = a.rotation_angle_to(&b);
            if dp > 1e-9 || dr > 1e-9 {
                return Err(NotOpw(format!(
                    "derived OPW model disagrees with the URDF by {dp:.3e} m / {dr:.3e} rad at q = {q:?}"
                )));
            }
        }
        Ok(solver)
    }

    /// OPW joint angles of URDF joint values.
    #[inline]
    pub fn theta_of(&self, q: &[f64; 6]) -> [f64; 6] {
        std::array::from_fn(|i| self.sign[i] * q[i] + self.offset[i])
    }

    /// FK in OPW frames: the OPW flange in the OPW base.
    pub fn fk_opw(&self, t: &[f64; 6]) -> Pose {
        let p = &self.params;
        let r1 = rot_z(t[0]);
        let r2 = r1 * rot_y(t[1]);
        let elbow = r1 * Vector3::new(p.a1, p.b, p.c1) + r2 * Vector3::new(0.0, 0.0, p.c2);
        let r3 = r2 * rot_y(t[2]);
        let wrist = elbow + r3 * Vector3::new(p.a2, 0.0, p.c3);
        let r = r3 * rot_z(t[3]) * rot_y(t[4]) * rot_z(t[5]);
        Pose::new(r, wrist + r * Vector3::new(0.0, 0.0, p.c4))
    }

    /// FK of the URDF tip in the robot base through the OPW model (equals the chain's FK).
    pub fn fk(&self, q: &[f64; 6]) -> Pose {
        self.opw_base_in_base
            .compose(&self.fk_opw(&self.theta_of(q)))
            .compose(&self.tip_in_opw_flange)
    }

    /// The configuration of a joint vector (geometric, see [`Config`]).
    pub fn config_of(&self, q: &[f64; 6]) -> Config {
        let t = self.theta_of(q);
        let p = &self.params;
        let t23 = t[1] + t[2];
        let x_wrist = p.a1 + p.c2 * t[1].sin() + p.a2 * t23.cos() + p.c3 * t23.sin();
        let shoulder = if x_wrist >= 0.0 {
            Shoulder::Front
        } else {
            Shoulder::Back
        };
        let bend_positive = wrap_pi(t[2] + self.phi3) >= 0.0;
        let elbow = match (shoulder, bend_positive) {
            (Shoulder::Front, true) | (Shoulder::Back, false) => Elbow::Up,
            _ => Elbow::Down,
        };
        let wrist = if wrap_pi(t[4]) >= 0.0 {
            Wrist::NoFlip
        } else {
            Wrist::Flip
        };
        Config { shoulder, elbow, wrist }
    }

    /// All solutions within joint limits for the tip pose `tip_in_base`; each axis takes the turn
    /// (q + 2πk) nearest to `seed` that fits its limits. Deterministic order: [`Config::index`].
    pub fn solve_all(&self, tip_in_base: &Pose, seed: &[f64; 6], out: &mut IkSolutions) {
        out.len = 0;
        let target = self.opw_target(tip_in_base);
        for shoulder in [Shoulder::Front, Shoulder::Back] {
            for elbow in [Elbow::Up, Elbow::Down] {
                let Some(branch) = self.branch(&target, shoulder, elbow, seed) else {
                    continue;
                };
                for wrist in [Wrist::NoFlip, Wrist::Flip] {
                    let t = match wrist {
                        Wrist::NoFlip => branch.t,
                        // A singular wrist's flip is the same joint vector as the no-flip one.
                        Wrist::Flip if branch.singularity.wrist => continue,
                        Wrist::Flip => flipped(&branch.t),
                    };
                    if let Ok(q) = self.to_joints(&t, seed) {
                        out.items[out.len] = IkSolution {
                            q,
                            config: Config { shoulder, elbow, wrist },
                            singularity: branch.singularity,
                        };
                        out.len += 1;
                    }
                }
            }
        }
    }

    /// The solution of one configuration, each axis on the turn nearest to `seed` among those
    /// within its limits.
    #[inline]
    pub fn solve_config(&self, tip_in_base: &Pose, config: Config, seed: &[f64; 6]) -> Result<IkSolution, IkFailure> {
        self.solve_one(tip_in_base, config, seed, false)
    }

    /// For tracking a path: the solution of one configuration with every axis on the turn nearest
    /// to `seed` (the previous sample), which must be within limits. A continuous motion never
    /// changes turn, so a value past a limit is a [`IkFailure::JointLimit`], not a jump.
    #[inline]
    pub fn solve_tracking(&self, tip_in_base: &Pose, config: Config, seed: &[f64; 6]) -> Result<IkSolution, IkFailure> {
        self.solve_one(tip_in_base, config, seed, true)
    }

    #[inline]
    fn solve_one(
        &self,
        tip_in_base: &Pose,
        config: Config,
        seed: &[f64; 6],
        tracking: bool,
    ) -> Result<IkSolution, IkFailure> {
        self.solve_opw(&self.opw_target(tip_in_base), config, seed, tracking)
    }

    /// The robot base in the OPW base frame. With [`Self::opw_flange_in_tip`] it gives the OPW
    /// flange pose that [`Self::solve_opw`] takes for a tip pose:
    /// `base_in_opw_base.compose(&tip_in_base).compose(opw_flange_in_tip)` (in that order, the
    /// same bits as [`Self::solve_config`] uses), so a caller solving many poses can reuse
    /// products that stay the same between them.
    pub fn base_in_opw_base(&self) -> &Pose {
        &self.base_in_opw_base
    }

    /// The OPW flange frame in the URDF tip frame (see [`Self::base_in_opw_base`]).
    pub fn opw_flange_in_tip(&self) -> &Pose {
        &self.opw_flange_in_tip
    }

    /// [`Self::solve_config`] (`tracking` false) or [`Self::solve_tracking`] (`tracking` true)
    /// of the OPW flange pose in the OPW base (see [`Self::base_in_opw_base`]); the same result,
    /// to the last bit, as those give for the tip pose it comes from.
    #[inline]
    pub fn solve_opw(
        &self,
        opw_flange_in_opw_base: &Pose,
        config: Config,
        seed: &[f64; 6],
        tracking: bool,
    ) -> Result<IkSolution, IkFailure> {
        let target = opw_flange_in_opw_base;
        let branch = self
            .branch(target, config.shoulder, config.elbow, seed)
            .ok_or(IkFailure::Unreachable)?;
        let t = match config.wrist {
            Wrist::Flip if !branch.singularity.wrist => flipped(&branch.t),
            _ => branch.t,
        };
        let q = if tracking {
            self.to_joints_tracking(&t, seed)?
        } else {
            self.to_joints(&t, seed)?
        };
        Ok(IkSolution {
            q,
            config,
            singularity: branch.singularity,
        })
    }

    /// The seed-independent part of [`Self::solve_opw`] for the [`OPW_LANES`] poses in
    /// `lanes.targets` (OPW flange in the OPW base) in `config`, evaluated in SIMD lanes; then
    /// [`Self::finish_lane`] gives each pose's solution from its seed. A path's consecutive
    /// timing nodes share the configuration, and the geometry of a node needs the seed only on
    /// the rare paths (wrist centre on axis 1, singular wrist), so several nodes' square roots,
    /// divisions and inverse trigonometric functions can run side by side before the per-node
    /// turn choice is made in order.
    ///
    /// Every lane performs the scalar path's operations in its order (IEEE-rounded lane-wise
    /// arithmetic, the same vectorised atan2), so a lane's angles are the scalar path's bits.
    /// Lanes off the common geometry (out of reach, any singularity, non-finite values) and
    /// arms with a shoulder offset `b != 0` are left to the scalar path by `finish_lane`.
    pub fn prepare_lanes(&self, lanes: &mut OpwLanes, config: Config) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, just checked.
            unsafe { self.prepare_lanes_avx(lanes, config) };
            return;
        }
        self.prepare_lanes_body(lanes, config);
    }

    /// [`Self::prepare_lanes`] compiled for AVX: the lanes' packed arithmetic in 256-bit
    /// registers where the compiler joins `wide`'s SSE2 halves. AVX's packed arithmetic rounds as
    /// SSE2's does (IEEE 754), and without the `fma` feature nothing is fused: the same bits.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn prepare_lanes_avx(&self, lanes: &mut OpwLanes, config: Config) {
        self.prepare_lanes_body(lanes, config)
    }

    /// The body of [`Self::prepare_lanes`] (inlined into each build of it).
    #[inline(always)]
    fn prepare_lanes_body(&self, lanes: &mut OpwLanes, config: Config) {
        lanes.config = config;
        lanes.ready = [false; OPW_LANES];
        let p = &self.params;
        if p.b != 0.0 {
            // The offset's angle beta takes hypot and a scalar atan2: the scalar path.
            return;
        }
        let targets = &lanes.targets;
        let rot = |i: usize, j: usize| lane_values(targets, |t| t.rotation[(i, j)]);
        let (r00, r01, r02) = (rot(0, 0), rot(0, 1), rot(0, 2));
        let (r10, r11, r12) = (rot(1, 0), rot(1, 1), rot(1, 2));
        let (r20, r21, r22) = (rot(2, 0), rot(2, 1), rot(2, 2));
        let splat = f64x4::splat;
        // The arm: the operations of `arm_geometry` with b = 0 (beta = b, sin 0, cos 1).
        let c4 = splat(p.c4);
        let cx = lane_values(targets, |t| t.translation.x) - r02 * c4;
        let cy = lane_values(targets, |t| t.translation.y) - r12 * c4;
        let cz = lane_values(targets, |t| t.translation.z) - r22 * c4;
        let rho2 = cx * cx + cy * cy;
        let rho2_off = rho2 - splat(p.b * p.b);
        // Not shoulder-singular (and so neither inside the offset's cylinder nor on axis 1).
        let mut ready = rho2_off.simd_ge(splat(SHOULDER_SINGULAR_RHO2));
        let r = rho2_off.max(splat(0.0)).sqrt();
        let nx1 = r - splat(p.a1);
        let (beta, sin_beta, cos_beta) = (splat(p.b), splat(0.0), splat(1.0));
        let inv_rho = splat(1.0) / rho2.sqrt();
        let (sin_psi, cos_psi) = (cy * inv_rho, cx * inv_rho);
        let tmp3 = cz - splat(p.c1);
        let k2 = splat(self.k * self.k);
        let c2 = splat(p.c2);
        let (s1, c1, s2, gamma_y) = match config.shoulder {
            Shoulder::Front => (
                sin_psi * cos_beta - cos_psi * sin_beta,
                cos_psi * cos_beta + sin_psi * sin_beta,
                nx1 * nx1 + tmp3 * tmp3,
                nx1,
            ),
            Shoulder::Back => {
                let n2 = nx1 + splat(2.0 * p.a1);
                (
                    -(sin_psi * cos_beta + cos_psi * sin_beta),
                    -(cos_psi * cos_beta - sin_psi * sin_beta),
                    n2 * n2 + tmp3 * tmp3,
                    -n2,
                )
            }
        };
        let s = s2.sqrt();
        ready &= s.simd_ge(splat(ARM_MIN_REACH));
        let cos_a = (s2 + c2 * c2 - k2) / (splat(2.0) * s * c2);
        let cos_b = (s2 - c2 * c2 - k2) / (splat(2.0) * c2 * splat(self.k));
        // In reach, and not elbow-singular (which implies cos_b in reach).
        ready = ready & cos_a.abs().simd_le(splat(1.0 + REACH_TOL)) & cos_b.abs().simd_le(splat(1.0 - ELBOW_SINGULAR));
        let one = splat(1.0);
        let cos_a = cos_a.max(-one).min(one);
        let cos_b = cos_b.max(-one).min(one);
        let sin_a = ((one - cos_a) * (one + cos_a)).sqrt();
        let sin_bb = ((one - cos_b) * (one + cos_b)).sqrt();
        let bend_positive = matches!(
            (config.shoulder, config.elbow),
            (Shoulder::Front, Elbow::Up) | (Shoulder::Back, Elbow::Down)
        );
        let (y2, x2, sin_bend) = if bend_positive {
            (gamma_y * cos_a - tmp3 * sin_a, tmp3 * cos_a + gamma_y * sin_a, sin_bb)
        } else {
            (gamma_y * cos_a + tmp3 * sin_a, tmp3 * cos_a - gamma_y * sin_a, -sin_bb)
        };
        let inv_s = one / s;
        let (sin_t2, cos_t2) = (y2 * inv_s, x2 * inv_s);
        let (sin_phi3, cos_phi3) = (splat(self.sin_phi3), splat(self.cos_phi3));
        let sin_t3 = sin_bend * cos_phi3 - cos_b * sin_phi3;
        let cos_t3 = cos_b * cos_phi3 + sin_bend * sin_phi3;
        let s23 = sin_t2 * cos_t3 + cos_t2 * sin_t3;
        let c23 = cos_t2 * cos_t3 - sin_t2 * sin_t3;
        // The wrist: the operations of `WristGeometry::of` off the singularity.
        let u = r02 * c1 + r12 * s1;
        let v = r12 * c1 - r02 * s1;
        let (w02, w12, m) = (u * c23 - r22 * s23, v, u * s23 + r22 * c23);
        let sin5 = (w02 * w02 + w12 * w12).sqrt();
        let w20 = (r00 * c1 + r10 * s1) * s23 + r20 * c23;
        let w21 = (r01 * c1 + r11 * s1) * s23 + r21 * c23;
        // Off the singular wrist; finite entries of the rows t6 takes (the other angles' arguments
        // are finite where the arm's tests pass): the lanes' atan2 needs no infinity.
        ready &= sin5.simd_ge(splat(WRIST_SINGULAR)) & w20.is_finite() & w21.is_finite();
        let ready_bits = ready.to_bitmask();
        if ready_bits == 0 {
            return;
        }
        // Array literals, not `.map(f64x4::to_array)`: the maps went through memcpy.
        let y = [
            cy.to_array(),
            y2.to_array(),
            sin_bb.to_array(),
            w12.to_array(),
            sin5.to_array(),
            w21.to_array(),
        ];
        let x = [
            cx.to_array(),
            x2.to_array(),
            cos_b.to_array(),
            w02.to_array(),
            m.to_array(),
            (-w20).to_array(),
        ];
        let a = atan2_lanes(&y, &x);
        let [psi, t2, bb, t4, t5, t6] = [0, 1, 2, 3, 4, 5].map(|k| f64x4::new(a[k]));
        // `t1_from_psi`, the bend to t3, and `flipped` for the flip.
        let t1 = match config.shoulder {
            Shoulder::Front => psi - beta,
            Shoulder::Back => psi + beta - splat(PI),
        };
        let phi3 = splat(self.phi3);
        let t3 = if bend_positive { bb - phi3 } else { -bb - phi3 };
        let (t4, t5, t6) = match config.wrist {
            Wrist::NoFlip => (t4, t5, t6),
            Wrist::Flip => (t4 + splat(PI), -t5, t6 - splat(PI)),
        };
        // Axis-major, as computed: `finish_lane` reads a lane's six values across the rows.
        lanes.t = [
            t1.to_array(),
            t2.to_array(),
            t3.to_array(),
            t4.to_array(),
            t5.to_array(),
            t6.to_array(),
        ];
        lanes.ready = [0, 1, 2, 3].map(|lane| ready_bits & (1 << lane) != 0);
    }

    /// The solution of lane `lane` of `lanes` (prepared by [`Self::prepare_lanes`]) nearest
    /// `seed`: exactly what [`Self::solve_opw`] gives for that lane's target and configuration.
    #[inline]
    pub fn finish_lane(
        &self,
        lanes: &OpwLanes,
        lane: usize,
        seed: &[f64; 6],
        tracking: bool,
    ) -> Result<IkSolution, IkFailure> {
        let mut q = [0.0; 6];
        let singularity = self.finish_lane_into(lanes, lane, seed, tracking, &mut q)?;
        Ok(IkSolution {
            q,
            config: lanes.config,
            singularity,
        })
    }

    /// [`Self::finish_lane`] with the joint values written to `q` (left unspecified on an
    /// error): the caller's buffer instead of a returned solution to copy from.
    #[inline]
    pub fn finish_lane_into(
        &self,
        lanes: &OpwLanes,
        lane: usize,
        seed: &[f64; 6],
        tracking: bool,
        q: &mut [f64; 6],
    ) -> Result<Singularity, IkFailure> {
        if !lanes.ready[lane] {
            let sol = self.solve_opw(&lanes.targets[lane], lanes.config, seed, tracking)?;
            *q = sol.q;
            return Ok(sol.singularity);
        }
        if tracking {
            if let Some(common) = self.tracking_common_case(|axis| lanes.t[axis][lane], seed) {
                *q = common;
                return Ok(Singularity::default());
            }
        }
        let t = lanes.t.map(|axis| axis[lane]);
        *q = if tracking {
            self.to_joints_tracking_axes(&t, seed)?
        } else {
            self.to_joints(&t, seed)?
        };
        // A ready lane is off every singularity (see `prepare_lanes`).
        Ok(Singularity::default())
    }

    #[inline]
    fn opw_target(&self, tip_in_base: &Pose) -> Pose {
        self.base_in_opw_base
            .compose(tip_in_base)
            .compose(&self.opw_flange_in_tip)
    }

    /// OPW angle `i` of URDF joint values (one axis of [`Self::theta_of`], same bits).
    #[inline]
    fn theta_axis(&self, q: &[f64; 6], i: usize) -> f64 {
        self.sign[i] * q[i] + self.offset[i]
    }

    /// The no-flip solution of one shoulder and elbow branch (OPW angles) and its singularities;
    /// the flip is [`flipped`] of it unless the wrist is singular. Six inverse trigonometric
    /// functions, evaluated together (see [`atan2_six`]): the sines and cosines of t1 and t2 + t3
    /// come from the geometry by angle addition, not from the angles, so every argument is known
    /// before the first of them.
    #[inline]
    fn branch(&self, target: &Pose, shoulder: Shoulder, elbow: Elbow, seed: &[f64; 6]) -> Option<BranchAngles> {
        let arm = self.arm_geometry(target, shoulder, elbow, seed)?;
        let wrist = WristGeometry::of(&target.rotation, &arm);
        let [psi, t2, bb, t4, t5, t6] = atan2_six(
            [arm.psi.0, arm.t2.0, arm.bend.0, wrist.t4.0, wrist.t5.0, wrist.t6.0],
            [arm.psi.1, arm.t2.1, arm.bend.1, wrist.t4.1, wrist.t5.1, wrist.t6.1],
        );
        let t1 = arm.t1_from_psi(arm.psi_on_axis.unwrap_or(psi));
        let t3 = if arm.bend_positive {
            bb - self.phi3
        } else {
            -bb - self.phi3
        };
        let (t4, t5, t6) = match wrist.singular {
            // Only t4 + t6 (m = 1) or t4 - t6 (m = -1) is defined: t4 from the seed; the t4 lane
            // holds that sum or difference.
            Some(m_positive) => {
                let t4_seed = self.theta_axis(seed, 3);
                if m_positive {
                    (t4_seed, 0.0, t4 - t4_seed)
                } else {
                    (t4_seed, PI, t4_seed - t4)
                }
            }
            None => (t4, t5, t6),
        };
        Some(BranchAngles {
            t: [t1, t2, t3, t4, t5, t6],
            singularity: Singularity {
                wrist: wrist.singular.is_some(),
                shoulder: arm.shoulder_singular,
                elbow: arm.elbow_singular,
            },
        })
    }

    /// The arm's part of [`Self::branch`]: the atan2 arguments of psi (axis 1 towards the wrist
    /// centre), t2 and the elbow's bend, the sines and cosines of t1 and t2 + t3, or None when
    /// out of reach.
    #[inline]
    fn arm_geometry(&self, target: &Pose, shoulder: Shoulder, elbow: Elbow, seed: &[f64; 6]) -> Option<ArmGeometry> {
        let p = &self.params;
        let ez = target.rotation.column(2);
        let c = target.translation - ez * p.c4;
        let rho2 = c.x * c.x + c.y * c.y;
        if rho2 < p.b * p.b - 1e-15 {
            return None; // wrist centre inside the cylinder of radius |b| around axis 1
        }
        let shoulder_singular = rho2 - p.b * p.b < SHOULDER_SINGULAR_RHO2;
        let r = (rho2 - p.b * p.b).max(0.0).sqrt();
        let nx1 = r - p.a1;
        // Axis 1 turns by psi = atan2(c.y, c.x) less the angle beta = atan2(b, r) of the offset b
        // (front), or by psi + beta - pi (back). beta is b itself when b = 0 (atan2(±0, x >= +0),
        // and nx1 + a1 >= +0 as r >= 0): the usual arm skips the call.
        let r_beta = nx1 + p.a1;
        let (beta, sin_beta, cos_beta) = if p.b == 0.0 {
            (p.b, 0.0, 1.0)
        } else {
            let h = p.b.hypot(r_beta);
            (atan2(p.b, r_beta), p.b / h, r_beta / h)
        };
        let on_axis = rho2 < 1e-24;
        let (sin_psi, cos_psi) = if on_axis {
            (0.0, 1.0)
        } else {
            let inv_rho = 1.0 / rho2.sqrt();
            (c.y * inv_rho, c.x * inv_rho)
        };
        let tmp3 = c.z - p.c1;
        let k2 = self.k * self.k;
        let c2 = p.c2;
        // sin and cos of t1, s² and the wrist centre seen from axis 2 as the point (gamma_y, tmp3).
        let (s1, c1, s2, gamma_y) = match shoulder {
            Shoulder::Front => (
                sin_psi * cos_beta - cos_psi * sin_beta,
                cos_psi * cos_beta + sin_psi * sin_beta,
                nx1 * nx1 + tmp3 * tmp3,
                nx1,
            ),
            Shoulder::Back => {
                let n2 = nx1 + 2.0 * p.a1;
                // sin and cos of (psi + beta) - pi
                (
                    -(sin_psi * cos_beta + cos_psi * sin_beta),
                    -(cos_psi * cos_beta - sin_psi * sin_beta),
                    n2 * n2 + tmp3 * tmp3,
                    -n2,
                )
            }
        };
        // Wrist centre on axis 1: any t1 works; keep the seed's (then sin and cos of t1 from it).
        let psi_on_axis = on_axis.then(|| self.theta_axis(seed, 0) + atan2(p.b, r));
        let (s1, c1) = match psi_on_axis {
            Some(psi) => t1_from_psi(shoulder, psi, beta).sin_cos(),
            None => (s1, c1),
        };
        let s = s2.sqrt();
        if s < ARM_MIN_REACH {
            return None;
        }
        let cos_a = (s2 + c2 * c2 - k2) / (2.0 * s * c2);
        let cos_b = (s2 - c2 * c2 - k2) / (2.0 * c2 * self.k);
        if cos_a.abs() > 1.0 + REACH_TOL || cos_b.abs() > 1.0 + REACH_TOL {
            return None;
        }
        let elbow_singular = cos_b.abs() > 1.0 - ELBOW_SINGULAR;
        let cos_a = cos_a.clamp(-1.0, 1.0);
        let cos_b = cos_b.clamp(-1.0, 1.0);
        // Both angles are in [0, pi], so their sines are >= 0; (1 - c)(1 + c) keeps the digits
        // near c = ±1 that 1 - c² loses.
        let sin_a = ((1.0 - cos_a) * (1.0 + cos_a)).sqrt();
        let sin_bb = ((1.0 - cos_b) * (1.0 + cos_b)).sqrt();
        // Positive bend (t3 + phi3 > 0) is elbow-up in front and elbow-down behind.
        let bend_positive = matches!(
            (shoulder, elbow),
            (Shoulder::Front, Elbow::Up) | (Shoulder::Back, Elbow::Down)
        );
        // t2 = gamma -+ a is the angle of the point (gamma_y, tmp3) rotated by -+a (its length
        // is s); t3 = +-bb - phi3.
        let (y2, x2, sin_bend) = if bend_positive {
            (gamma_y * cos_a - tmp3 * sin_a, tmp3 * cos_a + gamma_y * sin_a, sin_bb)
        } else {
            (gamma_y * cos_a + tmp3 * sin_a, tmp3 * cos_a - gamma_y * sin_a, -sin_bb)
        };
        let inv_s = 1.0 / s;
        let (sin_t2, cos_t2) = (y2 * inv_s, x2 * inv_s);
        let sin_t3 = sin_bend * self.cos_phi3 - cos_b * self.sin_phi3;
        let cos_t3 = cos_b * self.cos_phi3 + sin_bend * self.sin_phi3;
        Some(ArmGeometry {
            psi: (c.y, c.x),
            t2: (y2, x2),
            bend: (sin_bb, cos_b),
            psi_on_axis,
            shoulder,
            beta,
            bend_positive,
            s1,
            c1,
            s23: sin_t2 * cos_t3 + cos_t2 * sin_t3,
            c23: cos_t2 * cos_t3 - sin_t2 * sin_t3,
            shoulder_singular,
            elbow_singular,
        })
    }

    /// OPW angles to URDF joint values on the turn nearest to `seed`, which must be within limits.
    /// The common case first, without branches: every axis within [`NO_TURN_BELOW_RAD`] of its
    /// seed (no turn to choose, `nearest_turn`'s first branch) and within its limits; otherwise
    /// [`Self::to_joints_tracking_axes`], which finds the failure or the turns.
    #[inline]
    fn to_joints_tracking(&self, t: &[f64; 6], seed: &[f64; 6]) -> Result<[f64; 6], IkFailure> {
        match self.tracking_common_case(|i| t[i], seed) {
            Some(q) => Ok(q),
            None => self.to_joints_tracking_axes(t, seed),
        }
    }

    /// [`Self::to_joints_tracking`]'s common case, the OPW angles `t(axis)`; None off it. (A
    /// lane's angles are read in place: copied into an array first, they were loaded back in
    /// pairs before the copies had landed, a stall.)
    #[inline(always)]
    fn tracking_common_case(&self, t: impl Fn(usize) -> f64, seed: &[f64; 6]) -> Option<[f64; 6]> {
        let mut q = [0.0; 6];
        let mut common = true;
        for i in 0..6 {
            let raw = self.sign[i] * (t(i) - self.offset[i]);
            let d = seed[i] - raw;
            // `nearest_turn` within half a turn: q + 2π (±0), the same bits.
            let v = raw + TWO_PI * 0.0f64.copysign(d);
            let (lower, upper) = (self.lower[i], self.upper[i]);
            common &= (d.abs() < NO_TURN_BELOW_RAD) & (v >= self.lower_with_tol[i]) & (v <= self.upper_with_tol[i]);
            // `clamp`'s result where the limits hold (v not NaN then), written as selects.
            q[i] = if v < lower {
                lower
            } else if v > upper {
                upper
            } else {
                v
            };
        }
        common.then_some(q)
    }

    /// [`Self::to_joints_tracking`] axis by axis: the first axis past its limit fails.
    #[inline(never)]
    fn to_joints_tracking_axes(&self, t: &[f64; 6], seed: &[f64; 6]) -> Result<[f64; 6], IkFailure> {
        let mut q = [0.0; 6];
        for i in 0..6 {
            let v = nearest_turn(self.sign[i] * (t[i] - self.offset[i]), seed[i]);
            if v < self.lower_with_tol[i] || v > self.upper_with_tol[i] {
                return Err(IkFailure::JointLimit { axis: i, value: v });
            }
            q[i] = v.clamp(self.lower[i], self.upper[i]);
        }
        Ok(q)
    }

    /// OPW angles to URDF joint values on the turn nearest to `seed` within limits.
    #[inline]
    fn to_joints(&self, t: &[f64; 6], seed: &[f64; 6]) -> Result<[f64; 6], IkFailure> {
        let mut q = [0.0; 6];
        for i in 0..6 {
            let raw = self.sign[i] * (t[i] - self.offset[i]);
            q[i] = nearest_turn_within(raw, seed[i], self.lower[i], self.upper[i]).ok_or(IkFailure::JointLimit {
                axis: i,
                value: nearest_turn(raw, seed[i]),
            })?;
        }
        Ok(q)
    }
}

/// One shoulder and elbow branch before its inverse trigonometric functions (see
/// [`OpwSolver::branch`]).
struct ArmGeometry {
    /// atan2 arguments (y, x) of psi, t2 and the elbow's bend bb (t3 = ±bb - phi3).
    psi: (f64, f64),
    t2: (f64, f64),
    bend: (f64, f64),
    /// psi when the wrist centre is on axis 1 (from the seed; the psi lane is then unused).
    psi_on_axis: Option<f64>,
    shoulder: Shoulder,
    /// The angle of the shoulder offset b seen from axis 1.
    beta: f64,
    /// t3 + phi3 > 0
    bend_positive: bool,
    /// sin and cos of t1 and of t2 + t3
    s1: f64,
    c1: f64,
    s23: f64,
    c23: f64,
    shoulder_singular: bool,
    elbow_singular: bool,
}

impl ArmGeometry {
    #[inline]
    fn t1_from_psi(&self, psi: f64) -> f64 {
        t1_from_psi(self.shoulder, psi, self.beta)
    }
}

/// t1 of the shoulder branch from psi and beta (see [`OpwSolver::arm_geometry`]).
#[inline]
fn t1_from_psi(shoulder: Shoulder, psi: f64, beta: f64) -> f64 {
    match shoulder {
        Shoulder::Front => psi - beta,
        Shoulder::Back => psi + beta - PI,
    }
}

/// The wrist's part of [`OpwSolver::branch`]: atan2 arguments (y, x) from the entries of
/// `W = Ry(-t23) Rz(-t1) r` (r the OPW flange rotation in the OPW base) that each angle needs.
struct WristGeometry {
    t4: (f64, f64),
    t5: (f64, f64),
    t6: (f64, f64),
    /// Some(m > 0) when the wrist is singular: then `t4` holds the arguments of t4 + t6 (m = 1)
    /// or of t4 - t6 (m = -1), and t5, t6 are unused.
    singular: Option<bool>,
}

impl WristGeometry {
    #[inline]
    fn of(r: &Matrix3<f64>, arm: &ArmGeometry) -> WristGeometry {
        let (s1, c1, s23, c23) = (arm.s1, arm.c1, arm.s23, arm.c23);
        // Column 2 of Rz(-t1) r, x and y.
        let u = r[(0, 2)] * c1 + r[(1, 2)] * s1;
        let v = r[(1, 2)] * c1 - r[(0, 2)] * s1;
        // Column 2 of W is (sin t5 cos t4, sin t5 sin t4, cos t5).
        let (w02, w12, m) = (u * c23 - r[(2, 2)] * s23, v, u * s23 + r[(2, 2)] * c23);
        // |sin t5| from the column's other two entries, not sqrt(1 - m²): accurate near the
        // singularity, where one rounding of m alone moves sqrt(1 - m²) by 1.5e-8.
        let sin5 = (w02 * w02 + w12 * w12).sqrt();
        // Row 2 of W, x and y: (-sin t5 cos t6, sin t5 sin t6).
        let w20 = (r[(0, 0)] * c1 + r[(1, 0)] * s1) * s23 + r[(2, 0)] * c23;
        let w21 = (r[(0, 1)] * c1 + r[(1, 1)] * s1) * s23 + r[(2, 1)] * c23;
        let t4 = if sin5 < WRIST_SINGULAR {
            let w00 = c23 * (r[(0, 0)] * c1 + r[(1, 0)] * s1) - s23 * r[(2, 0)];
            let w10 = r[(1, 0)] * c1 - r[(0, 0)] * s1;
            if m > 0.0 {
                (w10, w00)
            } else {
                (-w10, -w00)
            }
        } else {
            (w12, w02)
        };
        WristGeometry {
            t4,
            t5: (sin5, m),
            t6: (w21, -w20),
            singular: (sin5 < WRIST_SINGULAR).then_some(m > 0.0),
        }
    }
}

/// The no-flip OPW angles of a branch and its singularities.
struct BranchAngles {
    t: [f64; 6],
    singularity: Singularity,
}

/// The wrist-flipped twin of a non-singular solution: (t4 + pi, -t5, t6 - pi).
#[inline]
fn flipped(t: &[f64; 6]) -> [f64; 6] {
    [t[0], t[1], t[2], t[3] + PI, -t[4], t[5] - PI]
}

/// Poses [`OpwSolver::prepare_lanes`] takes at once.
pub const OPW_LANES: usize = 4;

/// Whether [`OpwSolver::prepare_lanes`] gives the bits of [`OpwSolver::solve_opw`]: its atan2
/// multiplies and adds separately, as `wide`'s atan2 (the scalar path's) does on x86-64 built
/// without FMA, the default target. A build with FMA (`-C target-cpu=native`, x86-64-v3) or
/// another architecture fuses them in `wide`: callers then take the scalar path.
pub const LANES_GIVE_SCALAR_BITS: bool = cfg!(all(target_arch = "x86_64", not(target_feature = "fma")));

/// The seed-independent part of the IK of [`OPW_LANES`] poses in one configuration (see
/// [`OpwSolver::prepare_lanes`]): fill `targets`, prepare, then finish each lane in order.
#[derive(Clone, Copy, Debug)]
pub struct OpwLanes {
    /// The OPW flange poses in the OPW base (see [`OpwSolver::base_in_opw_base`]).
    pub targets: [Pose; OPW_LANES],
    config: Config,
    /// The OPW angles of each lane (axis-major: `t[axis][lane]`), the configuration's wrist
    /// applied, where `ready`.
    t: [[f64; OPW_LANES]; 6],
    /// Lanes on the common geometry; the others take the scalar path.
    ready: [bool; OPW_LANES],
}

impl Default for OpwLanes {
    fn default() -> Self {
        OpwLanes {
            targets: [Pose::IDENTITY; OPW_LANES],
            config: Config::DEFAULT,
            t: [[0.0; OPW_LANES]; 6],
            ready: [false; OPW_LANES],
        }
    }
}

impl OpwLanes {
    /// Whether lane `lane` took the lane path at the last [`OpwSolver::prepare_lanes`] (else
    /// [`OpwSolver::finish_lane`] solves it on the scalar path).
    pub fn ready(&self, lane: usize) -> bool {
        self.ready.get(lane).copied().unwrap_or(false)
    }
}

/// One value of each of the lanes' targets.
#[inline(always)]
fn lane_values(targets: &[Pose; OPW_LANES], value: impl Fn(&Pose) -> f64) -> f64x4 {
    f64x4::new([
        value(&targets[0]),
        value(&targets[1]),
        value(&targets[2]),
        value(&targets[3]),
    ])
}

/// Six angles of [`OPW_LANES`] lanes, `atan2(y[a][l], x[a][l])`, with the bits [`atan2_six`]
/// gives each of them where the arguments are finite: [`atan2_vcl`] on every value (compiled
/// for AVX where the CPU has it: four lanes an instruction, against the two of `wide`'s
/// SSE2 build), then libm's within [`HALF_TURN_BAND`] of ±pi as in `atan2_six`.
#[inline]
fn atan2_lanes(y: &[[f64; OPW_LANES]; 6], x: &[[f64; OPW_LANES]; 6]) -> [[f64; OPW_LANES]; 6] {
    let mut t = [[0.0; OPW_LANES]; 6];
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, just checked.
        unsafe { atan2_vcl_avx(y, x, &mut t) };
    } else {
        atan2_vcl_all(y, x, &mut t);
    }
    #[cfg(not(target_arch = "x86_64"))]
    atan2_vcl_all(y, x, &mut t);
    let band = PI - HALF_TURN_BAND;
    // The rows' masks ORed first (NaN compares false, as in the loop): one test in the common
    // case instead of 24.
    let near_half_turn = t.iter().fold(f64x4::splat(0.0).simd_gt(f64x4::splat(1.0)), |m, row| {
        m | f64x4::new(*row).abs().simd_gt(f64x4::splat(band))
    });
    if near_half_turn.any() {
        for a in 0..6 {
            for l in 0..OPW_LANES {
                if t[a][l].abs() > band {
                    t[a][l] = atan2(y[a][l], x[a][l]);
                }
            }
        }
    }
    t
}

/// [`atan2_vcl`] of every value, branch-free lane by lane (the compiler packs the loop).
#[inline(always)]
fn atan2_vcl_all(y: &[[f64; OPW_LANES]; 6], x: &[[f64; OPW_LANES]; 6], t: &mut [[f64; OPW_LANES]; 6]) {
    let (y, x) = (y.as_flattened(), x.as_flattened());
    for (t, (&y, &x)) in t.as_flattened_mut().iter_mut().zip(y.iter().zip(x)) {
        *t = atan2_vcl(y, x);
    }
}

/// [`atan2_vcl_all`] compiled for AVX. AVX's packed arithmetic rounds as SSE2's does (IEEE
/// 754), and without the `fma` feature nothing is fused: the same bits.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn atan2_vcl_avx(y: &[[f64; OPW_LANES]; 6], x: &[[f64; OPW_LANES]; 6], t: &mut [[f64; OPW_LANES]; 6]) {
    atan2_vcl_all(y, x, t)
}

/// Cephes' rational approximation `atan z = z + z³ P(z²) / Q(z²)` on |z| <= tan(pi/8)
/// (Moshier's `atan.c`; the coefficients of Agner Fog's vector class library and of `wide`),
/// lowest degree first.
const ATAN_P: [f64; 5] = [
    -64.85021904942025,
    -122.88666844901361,
    -75.00855792314705,
    -16.157537187333652,
    -0.8750608600031904,
];
const ATAN_Q: [f64; 5] = [
    194.5506571482614,
    485.3903996359137,
    432.88106049129027,
    165.02700983169885,
    24.858464901423062,
];
/// pi/2 less its double `FRAC_PI_2`: the low part added back to the reduced angle's offset.
const ATAN_MORE_BITS: f64 = 6.123233995736766e-17;

/// The vector class library's atan2 (`wide`'s `f64x4::atan2` and `f64x2::atan2` as built for
/// SSE2 without FMA) for one lane, operation for operation and so to the bit, for finite
/// arguments (the lanes' arguments are finite, see `prepare_lanes`; `wide` treats two
/// infinities apart). Reduction to the first octant, then to |z| <= tan(pi/8) by the offsets
/// pi/4 (t in [0.66, 1 + sqrt 2]) or pi/2 (beyond), the rational [`ATAN_P`] / [`ATAN_Q`], the
/// octant and the signs restored. Written with selects only, so that the lanes' loop packs.
#[inline(always)]
fn atan2_vcl(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, SQRT_2};
    // All ones where true: the selects below are bit operations, no branches.
    let mask = |c: bool| 0u64.wrapping_sub(c as u64);
    let select = |m: u64, a: f64, b: f64| f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m));
    let (x1, y1) = (x.abs(), y.abs());
    let swap = mask(y1 > x1);
    let (x2, y2) = (select(swap, y1, x1), select(swap, x1, y1));
    let t = y2 / x2;
    let not_big = mask(t <= SQRT_2 + 1.0);
    let not_small = mask(t >= 0.66);
    let offset = select(not_big, FRAC_PI_4, FRAC_PI_2);
    let offset = select(not_small, offset, 0.0);
    let low = select(not_big, ATAN_MORE_BITS * 0.5, ATAN_MORE_BITS);
    let low = select(not_small, low, 0.0);
    let a = select(not_big, t, 0.0);
    let a = select(not_small, a - 1.0, a);
    let b = select(not_big, 1.0, 0.0);
    let b = select(not_small, b + t, b);
    let z = a / b;
    let zz = z * z;
    let zz2 = zz * zz;
    let zz4 = zz2 * zz2;
    let (p, q) = (&ATAN_P, &ATAN_Q);
    // `wide`'s polynomial_4 and polynomial_5n (Q monic), their order of operations.
    let px = ((p[3] * zz + p[2]) * zz2 + (p[1] * zz + p[0])) + p[4] * zz4;
    let qx = zz2 * (zz * q[3] + q[2]) + (zz4 * (q[4] + zz) + (zz * q[1] + q[0]));
    let mut re = (px / qx) * (z * zz) + z;
    re += offset + low;
    re = select(swap, FRAC_PI_2 - re, re);
    // Both arguments ±0: zero (signed below).
    re = select(mask((x.to_bits() | y.to_bits()) & !SIGN_BIT == 0), 0.0, re);
    re = select(mask(x.is_sign_negative()), PI - re, re);
    // The sign of y.
    f64::from_bits(re.to_bits() ^ (y.to_bits() & SIGN_BIT))
}

/// The sign bit of an f64.
const SIGN_BIT: u64 = 1 << 63;

/// Joint limit tolerance (rad): values this close outside a limit count as on it.
pub const LIMIT_TOL: f64 = 1e-12;

/// `q + 2πk` closest to `seed`.
#[inline]
pub fn nearest_turn(q: f64, seed: f64) -> f64 {
    let d = seed - q;
    // Within less than half a turn of the seed (a path's next node, nearly always) the turn
    // count is zero with the sign of d / 2π, which is d's: `round_turns`' bits without the
    // division.
    if d.abs() < NO_TURN_BELOW_RAD {
        return q + TWO_PI * 0.0f64.copysign(d);
    }
    q + TWO_PI * round_turns(d / TWO_PI)
}

/// Seed distances (rad) for which `(seed - q) / 2π` surely rounds to zero turns: below pi by
/// far more than the division's rounding.
const NO_TURN_BELOW_RAD: f64 = 3.0;

/// `turns.round()`, without the call when `|turns| < 0.5` (a path's next sample, nearly always),
/// where `round` gives zero with the sign of `turns`: the same bits either way. (`round` is a
/// library call on x86-64 without SSE4.1, ~25 instructions.)
#[inline]
fn round_turns(turns: f64) -> f64 {
    if turns.abs() < 0.5 {
        0.0f64.copysign(turns)
    } else {
        turns.round()
    }
}

/// `q + 2πk` within `[lower, upper]` closest to `seed`, if any.
#[inline]
pub fn nearest_turn_within(q: f64, seed: f64, lower: f64, upper: f64) -> Option<f64> {
    let k_min = ((lower - LIMIT_TOL - q) / TWO_PI).ceil();
    let k_max = ((upper + LIMIT_TOL - q) / TWO_PI).floor();
    // Also None for a non-finite q (NaN bounds), where `clamp` would panic.
    if k_min > k_max || k_min.is_nan() || k_max.is_nan() {
        return None;
    }
    let k = round_turns((seed - q) / TWO_PI).clamp(k_min, k_max);
    Some((q + TWO_PI * k).clamp(lower, upper))
}

/// `atan2` of the IK's rare paths (the shoulder offset's angle, the wrist centre on axis 1,
/// angles near ±pi in [`atan2_six`]): the `libm` crate's (FreeBSD msun, as musl), within 1 ulp
/// like glibc's, in fewer instructions (about 100 a call against glibc 2.36's 147) and the same
/// bits on every platform.
#[inline]
fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// `atan2(y[i], x[i])` of the six angles of one IK branch at once: `wide`'s vectorised atan2
/// (Agner Fog's vector class library, the Cephes rational approximation; within 2 ulp of
/// libm's, see the test) on four and two lanes, about a quarter of the instructions of six
/// scalar calls. Within [`HALF_TURN_BAND`] of ±pi a lane takes libm's value instead (rare), so
/// that an axis at exactly ±180° (a symmetric placement's first node), whose turn nearest the
/// seed the last bit decides, is decided as by libm. The IK never uses a lane whose arguments
/// are both zero.
#[inline]
fn atan2_six(y: [f64; 6], x: [f64; 6]) -> [f64; 6] {
    let a = f64x4::new([y[0], y[1], y[2], y[3]]).atan2(f64x4::new([x[0], x[1], x[2], x[3]]));
    let b = f64x2::new([y[4], y[5]]).atan2(f64x2::new([x[4], x[5]]));
    let ([a0, a1, a2, a3], [b0, b1]) = (a.to_array(), b.to_array());
    let mut t = [a0, a1, a2, a3, b0, b1];
    let band = PI - HALF_TURN_BAND;
    if a.abs().simd_gt(f64x4::splat(band)).any() || b.abs().simd_gt(f64x2::splat(band)).any() {
        for i in 0..6 {
            if t[i].abs() > band {
                t[i] = atan2(y[i], x[i]);
            }
        }
    }
    t
}

/// Angles (rad) this close to ±pi come from libm's atan2 in [`atan2_six`]: far wider than the
/// 2 ulp (1e-15 rad) by which the two may differ there.
const HALF_TURN_BAND: f64 = 1e-9;

#[inline]
fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TWO_PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

#[inline]
fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

#[inline]
fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Midpoint of the common perpendicular of two lines, or None if they are parallel.
fn closest_point_between_lines(
    p1: &Vector3<f64>,
    u1: &Vector3<f64>,
    p2: &Vector3<f64>,
    u2: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let w0 = p1 - p2;
    let (a, b, c) = (u1.dot(u1), u1.dot(u2), u2.dot(u2));
    let (d, e) = (u1.dot(&w0), u2.dot(&w0));
    let den = a * c - b * b;
    if den.abs() < 1e-12 {
        return None;
    }
    let s = (b * e - c * d) / den;
    let t = (a * e - b * d) / den;
    Some(((p1 + u1 * s) + (p2 + u2 * t)) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ps_model::math::ulps;

    /// `to_joints_tracking`'s branch-free common case gives the axis-by-axis loop's result (the
    /// joint values' bits, or the same failure with the same axis and value) at random angles and
    /// seeds: near the seed, a turn away, past a limit, on a limit to within `LIMIT_TOL`, signed
    /// zeros, ±pi, near the no-turn threshold and NaN.
    #[test]
    fn tracking_common_case_is_the_axis_loop_to_the_bit() {
        use crate::sampling::seeded_rng;
        use rand::Rng;
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf");
        let robot = ps_model::urdf::load_urdf(&path, &ps_model::urdf::UrdfOptions::default()).unwrap();
        let s = OpwSolver::from_robot(&robot).unwrap();
        let mut rng = seeded_rng(5);
        let (mut common, mut failures) = (0, 0);
        for n in 0..300_000 {
            let mut seed = [0.0; 6];
            let mut t = [0.0; 6];
            for i in 0..6 {
                let (lo, hi) = (s.lower[i], s.upper[i]);
                seed[i] = rng.random_range(lo..hi);
                // q near the seed mostly; else a turn away, near a limit, beyond one, special.
                let q = match rng.random_range(0..12) {
                    0 => seed[i] + rng.random_range(-8.0..8.0),
                    1 => [lo, hi][rng.random_range(0..2)] + rng.random_range(-2e-12..2e-12),
                    2 => {
                        seed[i] + [3.0, -3.0, PI, -PI][rng.random_range(0..4)] * (1.0 + rng.random_range(-1e-15..1e-15))
                    }
                    3 => [0.0, -0.0, PI, -PI, hi + 0.1, lo - 0.1][rng.random_range(0..6)],
                    4 if n % 97 == 0 => f64::NAN,
                    _ => seed[i] + rng.random_range(-0.05..0.05),
                };
                t[i] = s.sign[i] * q + s.offset[i];
            }
            let fast = s.to_joints_tracking(&t, &seed);
            let reference = s.to_joints_tracking_axes(&t, &seed);
            match (fast, reference) {
                (Ok(a), Ok(b)) => assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{t:?} {seed:?}"),
                (Err(a), Err(b)) => {
                    failures += 1;
                    assert_eq!(format!("{a:?}"), format!("{b:?}"), "{t:?} {seed:?}")
                }
                (a, b) => panic!("{a:?} against {b:?} at {t:?} {seed:?}"),
            }
            let d_ok = (0..6).all(|i| (seed[i] - s.sign[i] * (t[i] - s.offset[i])).abs() < NO_TURN_BELOW_RAD);
            common += d_ok as usize;
        }
        // Both paths were exercised.
        assert!(common > 10_000 && failures > 10_000, "{common} {failures}");
    }

    #[test]
    fn round_turns_is_round_to_the_bit() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -2.5,
            1e300,
            -1e-300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        values.extend([0.5f64, 1.5, 2.5].iter().flat_map(|&h| {
            let (up, down) = (f64::from_bits(h.to_bits() + 1), f64::from_bits(h.to_bits() - 1));
            [up, down, -up, -down]
        }));
        values.extend((-4000..=4000).map(|i| i as f64 * 1.37e-3));
        for v in values {
            assert_eq!(round_turns(v).to_bits(), v.round().to_bits(), "{v:e}");
        }
        assert!(round_turns(f64::NAN).is_nan());
    }

    /// `nearest_turn` skips the division below [`NO_TURN_BELOW_RAD`]: the bits of the formula
    /// with it, at random values, at the threshold, near half and whole turns, signed zeros and
    /// non-finite values.
    #[test]
    fn nearest_turn_is_the_division_formula_to_the_bit() {
        use crate::sampling::seeded_rng;
        use rand::Rng;
        let reference = |q: f64, seed: f64| q + TWO_PI * (((seed - q) / TWO_PI).round());
        let mut rng = seeded_rng(3);
        let mut pairs: Vec<(f64, f64)> = (0..200_000)
            .map(|_| (rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0)))
            .collect();
        for d in [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            3.0,
            -3.0,
            PI,
            -PI,
            TWO_PI,
            0.5 * TWO_PI,
            7.0,
        ] {
            for q in [0.0, -0.0, 1.0, -2.5, 1e-17] {
                let d_next = f64::from_bits(d.to_bits() + 1);
                pairs.extend([(q, q + d), (q, q - d), (q, q + d_next), (q, q - d_next)]);
            }
        }
        pairs.extend([
            (f64::NAN, 0.0),
            (0.0, f64::NAN),
            (f64::INFINITY, 1.0),
            (1.0, f64::NEG_INFINITY),
        ]);
        for (q, seed) in pairs {
            let (got, want) = (nearest_turn(q, seed), reference(q, seed));
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{q:e} {seed:e}"
            );
        }
    }

    /// The lanes' atan2 ([`atan2_lanes`], on AVX where the CPU has it, and the portable
    /// [`atan2_vcl`]) has the bits of `wide`'s `f64x4::atan2` and `f64x2::atan2` ([`atan2_six`]'s)
    /// at finite arguments of every magnitude and sign, signed zeros, and near ±pi.
    #[test]
    #[cfg(all(target_arch = "x86_64", not(target_feature = "fma")))] // see LANES_GIVE_SCALAR_BITS
    fn atan2_lanes_are_wides_atan2_to_the_bit() {
        use crate::sampling::{seeded_rng, SmallRng};
        use rand::Rng;
        let mut rng = seeded_rng(5);
        let mut pairs = Vec::new();
        for _ in 0..240_000 {
            let mag = |rng: &mut SmallRng| 10f64.powf(rng.random_range(-300.0..300.0));
            let sign = |rng: &mut SmallRng| if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            pairs.push((sign(&mut rng) * mag(&mut rng), sign(&mut rng) * mag(&mut rng)));
            // Ratios near the reduction's thresholds 0.66 and 1 + sqrt 2, and near ±pi.
            let x = sign(&mut rng) * rng.random_range(0.1..10.0);
            let ratio = [0.66, std::f64::consts::SQRT_2 + 1.0, 1.0, 1e-17][rng.random_range(0..4)];
            pairs.push((x * ratio * (1.0 + rng.random_range(-1e-15..1e-15)), x));
        }
        for &v in &[0.0, -0.0, 1.0, -1.0, 5e-324, -2.5] {
            for &w in &[0.0, -0.0, 1.0, -1.0, 3.0, -5e-324] {
                pairs.push((v, w));
            }
        }
        for chunk in pairs.chunks_exact(24) {
            let y: [[f64; OPW_LANES]; 6] = std::array::from_fn(|a| std::array::from_fn(|l| chunk[4 * a + l].0));
            let x: [[f64; OPW_LANES]; 6] = std::array::from_fn(|a| std::array::from_fn(|l| chunk[4 * a + l].1));
            let got = atan2_lanes(&y, &x);
            for a in 0..6 {
                let yw = f64x4::new(y[a]);
                let want_4 = yw.atan2(f64x4::new(x[a])).to_array();
                let six = atan2_six(
                    [y[a][0], y[a][1], y[a][2], y[a][3], y[a][0], y[a][1]],
                    [x[a][0], x[a][1], x[a][2], x[a][3], x[a][0], x[a][1]],
                );
                for l in 0..OPW_LANES {
                    let (g, v) = (got[a][l], atan2_vcl(y[a][l], x[a][l]));
                    assert_eq!(g.to_bits(), six[l].to_bits(), "atan2({:e}, {:e})", y[a][l], x[a][l]);
                    if g.abs() <= PI - HALF_TURN_BAND {
                        assert_eq!(v.to_bits(), want_4[l].to_bits(), "atan2({:e}, {:e})", y[a][l], x[a][l]);
                    }
                }
                // atan2_six's two-lane half: the same function.
                assert_eq!(six[4].to_bits(), six[0].to_bits());
                assert_eq!(six[5].to_bits(), six[1].to_bits());
            }
        }
    }

    /// The batched atan2 of the IK agrees with libm's scalar atan2 (msun, < 1 ulp) within
    /// `ATAN2_SIX_MAX_ULPS` in every quadrant, at arguments from 1e-12 to 1e3 and their ratios
    /// (the IK's pairs are lengths of a metre or unit-vector components), on the axes and at
    /// signed zeros as atan2 defines them, and in every lane.
    #[test]
    fn atan2_six_is_atan2_within_two_ulps() {
        const ATAN2_SIX_MAX_ULPS: u64 = 2;
        use crate::sampling::{seeded_rng, SmallRng};
        use rand::Rng;
        let mut rng = seeded_rng(7);
        let mut pairs = Vec::new();
        for _ in 0..200_000 {
            let mag = |rng: &mut SmallRng| 10f64.powf(rng.random_range(-12.0..3.0));
            let sign = |rng: &mut SmallRng| if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            pairs.push((sign(&mut rng) * mag(&mut rng), sign(&mut rng) * mag(&mut rng)));
        }
        for &v in &[0.0, -0.0, 1.0, -1.0, 1e-300, -2.5] {
            for &w in &[0.0, -0.0, 1.0, -1.0, 3.0, -1e-7] {
                pairs.push((v, w));
            }
        }
        let mut worst = (0, 0.0, 0.0);
        for chunk in pairs.chunks(6) {
            let mut y = [0.5; 6];
            let mut x = [0.5; 6];
            for (i, &(yi, xi)) in chunk.iter().enumerate() {
                (y[i], x[i]) = (yi, xi);
            }
            for lane in 0..6 {
                // Rotate the lanes so every pair goes through every lane once in a while.
                let (mut yr, mut xr) = (y, x);
                yr.rotate_left(lane);
                xr.rotate_left(lane);
                let got = atan2_six(yr, xr);
                for i in 0..6 {
                    let want = libm::atan2(yr[i], xr[i]);
                    let d = ulps(got[i], want);
                    if d > worst.0 {
                        worst = (d, yr[i], xr[i]);
                    }
                }
            }
        }
        assert!(
            worst.0 <= ATAN2_SIX_MAX_ULPS,
            "{} ulps at atan2({:e}, {:e})",
            worst.0,
            worst.1,
            worst.2
        );
        // Near ±pi, libm's bits: there the Cephes form rounds pi - z without pi's low part.
        for y in [3e-16, 2.5e-16, -3e-16, 1e-17, 0.0, -0.0, 1e-10] {
            let got = atan2_six([y; 6], [-1.0; 6]);
            assert!(
                got.iter().all(|g| g.to_bits() == libm::atan2(y, -1.0).to_bits()),
                "atan2({y:e}, -1)"
            );
        }
    }
}
