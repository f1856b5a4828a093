//! Everything fixed during a scan (robot, tool, drives, cell, path, options), and the evaluation
//! of one placement in the published pipeline's order with early exit: capsule pre-filter, quick
//! check (IK and collision at a few points), full check (timed path: IK in one configuration,
//! joint limits, joint speeds, collision at every sample), then the energy simulation.

use crate::capsule::Capsule;
use ps_collision::{CollisionData, CollisionModel, Contact};
use ps_dynamics::{DynamicsError, DynamicsModel, EnergySummary, EnergyWorkspace, PowerModel, SampleOutput};
use ps_kinematics::{ArmIk, Chain, Config};
use ps_model::{Pose, RobotSetup};
use ps_motion::{
    GeometricPath, JointLimits, MotionError, MotionOptions, MotionPlanner, MotionWorkspace, PathFailure, PathSpec,
};

/// The pipeline stage that decided a placement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    Capsule,
    Quick,
    Full,
    /// The energy simulation (rejects only what it cannot compute, e.g. non-finite power).
    Energy,
}

impl Stage {
    pub fn name(&self) -> &'static str {
        match self {
            Stage::Capsule => "capsule",
            Stage::Quick => "quick",
            Stage::Full => "full",
            Stage::Energy => "energy",
        }
    }
}

/// Why a placement is infeasible: the stage, a reason code and a human detail.
#[derive(Clone, Debug, PartialEq)]
pub struct Rejection {
    pub stage: Stage,
    /// `outside_capsule`, `unreachable`, `joint_limit`, `joint_speed`, `configuration_jump`,
    /// `singularity`, `collision` or `non_finite_energy`.
    pub code: &'static str,
    pub detail: String,
}

/// The energy result of a feasible placement.
#[derive(Clone, Debug, PartialEq)]
pub struct Feasible {
    pub config: Config,
    /// Motor energy over one cycle (J), after the regeneration policy.
    pub energy_j: f64,
    pub energy_axis_j: Vec<f64>,
    pub peak_power_w: f64,
    pub mean_power_w: f64,
    pub cycle_time_s: f64,
    /// Standby (cabinet) energy over the cycle (J), which a power meter at the supply sees too.
    pub standby_energy_j: f64,
    pub utilisation: Utilisation,
}

impl Feasible {
    /// Motor plus standby energy over the cycle (J): what a meter at the supply would see.
    pub fn wall_energy_j(&self) -> f64 {
        self.energy_j + self.standby_energy_j
    }
}

/// Why a placement wins or loses: how close it comes to the wrist singularity and to the limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Utilisation {
    /// Smallest |q5| over the cycle (deg): the distance from the wrist singularity of a 6-axis
    /// spherical wrist; `None` for other arms.
    pub min_abs_q5_deg: Option<f64>,
    /// Highest |qd_i| / speed limit_i over the cycle and the axes.
    pub joint_speed: f64,
    /// Highest |motor torque_i| / peak torque_i over the cycle and the axes; `None` without
    /// drive data.
    pub torque: Option<f64>,
}

impl Rejection {
    /// The energy simulation failed: a NaN or infinity in the physics (absurd masses or drive
    /// data), never ranked; or arguments that do not fit the robot.
    pub fn energy_failure(e: &DynamicsError) -> Rejection {
        Rejection {
            stage: Stage::Energy,
            code: match e {
                DynamicsError::NonFinite(_) => "non_finite_energy",
                _ => "invalid_input",
            },
            detail: e.to_string(),
        }
    }
}

/// The verdict on one placement.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    Feasible(Feasible),
    Rejected(Rejection),
}

impl Verdict {
    /// Of two verdicts on the same placement (in two configurations), the one to keep: the
    /// feasible one with less energy (ties: `self`), else the feasible one, else `self`'s rejection.
    pub fn better(self, other: Verdict) -> Verdict {
        match (self, other) {
            (Verdict::Feasible(a), Verdict::Feasible(b)) => {
                Verdict::Feasible(if b.energy_j < a.energy_j { b } else { a })
            }
            (Verdict::Rejected(_), v @ Verdict::Feasible(_)) => v,
            (v, Verdict::Rejected(_)) => v,
        }
    }
}

/// The immutable description of one scan (or one placement): shared by all threads.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub setup: RobotSetup,
    pub path_spec: PathSpec,
    pub path: GeometricPath,
    pub chain: Chain,
    pub ik: ArmIk,
    pub limits: JointLimits,
    pub dynamics: DynamicsModel,
    pub power: PowerModel,
    pub motion: MotionOptions,
    pub collision: CollisionModel,
    pub capsule: Capsule,
    /// The motors' torque limits for timing (with drive data).
    pub torque_limits: Option<ps_motion::TorqueLimits>,
    pub tcp_in_flange: Pose,
    /// Points of the quick check, spread evenly along the path.
    pub quick_points: usize,
    /// The arm configuration the path file programs (a RAPID module's `cfx`), if any.
    pub programmed_config: Option<Config>,
    /// The IK seed of the path's first point the path file programs (a RAPID module's first
    /// robtarget's cf1, cf4, cf6 quadrants), if any.
    pub programmed_start_seed: Option<Vec<f64>>,
}

/// Per-thread scratch.
#[derive(Clone, Debug)]
pub struct Workspace {
    pub motion: MotionWorkspace,
    pub energy: EnergyWorkspace,
    pub collision: CollisionData,
    seed: Vec<f64>,
    q: Vec<f64>,
    /// Each axis's highest |qd| over the samples ([`Scenario::feasible`]'s scratch).
    peak_speed: Vec<f64>,
    /// Controller samples of the paths timed since [`Workspace::take_samples_timed`].
    samples_timed: u64,
}

impl Workspace {
    /// The controller samples of every path timed with this workspace since the last call (each
    /// successful [`Scenario::plan`] adds its samples), and restarts the count.
    pub fn take_samples_timed(&mut self) -> u64 {
        std::mem::take(&mut self.samples_timed)
    }
}

impl Scenario {
    pub fn new(
        setup: RobotSetup,
        path_spec: PathSpec,
        power: PowerModel,
        motion: MotionOptions,
        collision: CollisionModel,
    ) -> Result<Scenario, MotionError> {
        let chain = Chain::new(&setup.robot);
        let tcp_in_flange = setup.tcp_in_flange();
        for t in &path_spec.targets {
            if let Some(q) = t.move_kind.absolute_joints().filter(|q| q.len() != chain.dof()) {
                return Err(MotionError::Settings(format!(
                    "jointtarget {} has {} axes, the robot {}",
                    t.name,
                    q.len(),
                    chain.dof()
                )));
            }
        }
        let path = Self::nominal_path(&path_spec, &chain, &tcp_in_flange)?;
        let ik = ArmIk::for_robot(&setup.robot);
        let limits = JointLimits::new(&setup.robot, setup.drives.as_ref());
        let dynamics = DynamicsModel::new(&setup.robot, setup.tool.as_ref());
        let torque_limits = setup
            .drives
            .as_ref()
            .map(|d| ps_motion::TorqueLimits::new(dynamics.clone(), d));
        let capsule = Capsule::for_robot(&setup.robot, &tcp_in_flange)?;
        let scenario = Scenario {
            chain,
            setup,
            path_spec,
            path,
            ik,
            limits,
            dynamics,
            power,
            motion,
            collision,
            capsule,
            torque_limits,
            tcp_in_flange,
            quick_points: 10,
            programmed_config: None,
            programmed_start_seed: None,
        };
        // The options, limits and path are the same for every configuration: check them once.
        scenario.planner(scenario.motion.config)?;
        Ok(scenario)
    }

    /// The path's geometry at the identity placement. A path with absolute joint targets is
    /// placed per placement; this nominal geometry only checks the options and sizes the timing.
    fn nominal_path(spec: &PathSpec, chain: &Chain, tcp_in_flange: &Pose) -> Result<GeometricPath, MotionError> {
        GeometricPath::new(
            &Self::spec_at(spec, chain, tcp_in_flange, &Pose::IDENTITY).map_err(|p| {
                MotionError::Settings(format!(
                    "path '{}': {}: {} (fix: {})",
                    spec.name, p.field, p.problem, p.fix
                ))
            })?,
        )
    }

    /// This scenario with every target at `speed` (e.g. a search over the programmed speed): only
    /// the path is rebuilt, since the robot, limits, dynamics, capsule and collision model do not
    /// depend on the speed; without [`Scenario::new`]'s planner check (about as costly as an
    /// evaluation's timing), as the options were checked there and each planner built on the
    /// result checks its path.
    pub fn with_speed(&self, speed: ps_motion::Speed) -> Result<Scenario, MotionError> {
        let path_spec = self.path_spec.with_speed(speed);
        let path = Self::nominal_path(&path_spec, &self.chain, &self.tcp_in_flange)?;
        Ok(Scenario {
            path_spec,
            path,
            ..self.clone()
        })
    }

    /// `spec` with its absolute joint targets (MoveAbsJ) placed at `wobj_in_base`: the TCP of
    /// their joint values by forward kinematics.
    fn spec_at(
        spec: &PathSpec,
        chain: &Chain,
        tcp_in_flange: &Pose,
        wobj_in_base: &Pose,
    ) -> Result<PathSpec, ps_motion::path::TargetProblem> {
        // Lengths were checked against the chain in `new`: the identity is never used.
        spec.at_placement(wobj_in_base, |q| {
            chain.tip_pose(q).unwrap_or(Pose::IDENTITY).compose(tcp_in_flange)
        })
    }

    /// The path at `wobj_in_base` when it has absolute joint targets (MoveAbsJ: their TCP poses
    /// depend on the placement); `None` when [`Scenario::path`] is the same at every placement.
    pub fn placed_path(&self, wobj_in_base: &Pose) -> Result<Option<(PathSpec, GeometricPath)>, Rejection> {
        if !self.path_spec.has_absolute_joints() {
            return Ok(None);
        }
        let rejection = |detail: String| Rejection {
            stage: Stage::Full,
            code: "invalid_path",
            detail,
        };
        let spec = Self::spec_at(&self.path_spec, &self.chain, &self.tcp_in_flange, wobj_in_base)
            .map_err(|p| rejection(format!("{}: {} (fix: {})", p.field, p.problem, p.fix)))?;
        let path = GeometricPath::new(&spec).map_err(|e| rejection(e.to_string()))?;
        Ok(Some((spec, path)))
    }

    /// Times the path at `wobj_in_base` into `ws.motion` with `planner`, on the placed path when
    /// it has absolute joint targets (the same planner settings on [`Scenario::placed_path`]).
    pub fn plan(&self, planner: &MotionPlanner<'_>, wobj_in_base: &Pose, ws: &mut Workspace) -> Result<(), Rejection> {
        match self.placed_path(wobj_in_base)? {
            None => planner.plan(wobj_in_base, &mut ws.motion),
            Some((_, path)) => planner
                .for_path(&path)
                .map_err(|e| Self::input_rejection(Stage::Full, &e))?
                .plan(wobj_in_base, &mut ws.motion),
        }
        .map_err(|f| Self::path_rejection(Stage::Full, &f))?;
        ws.samples_timed += ws.motion.samples() as u64;
        Ok(())
    }

    /// Sets gravity in the base frame (m/s²) for the energy and for the torque-limited timing.
    pub fn set_gravity(&mut self, gravity_in_base: nalgebra::Vector3<f64>) {
        self.dynamics.gravity_in_base = gravity_in_base;
        if let Some(t) = self.torque_limits.as_mut() {
            t.model.gravity_in_base = gravity_in_base;
        }
    }

    pub fn workspace(&self) -> Workspace {
        let n = self.setup.robot.dof();
        Workspace {
            motion: MotionWorkspace::default(),
            energy: EnergyWorkspace::new(&self.dynamics),
            collision: self.collision.new_data(),
            seed: vec![0.0; n],
            q: vec![0.0; n],
            peak_speed: vec![0.0; n],
            samples_timed: 0,
        }
    }

    /// The motion planner in arm configuration `config` (an error only when the motion options
    /// were changed since [`Scenario::new`] checked them).
    pub fn planner(&self, config: Config) -> Result<MotionPlanner<'_>, MotionError> {
        let options = MotionOptions {
            config,
            ..self.motion.clone()
        };
        let planner = MotionPlanner::new(&self.path, &self.ik, &self.limits, &self.tcp_in_flange, options)?;
        match &self.programmed_start_seed {
            Some(seed) => planner.with_start_seed(seed),
            None => Ok(planner),
        }
    }

    /// The planner that also keeps the motors within their peak torque (see [`Scenario::settle`]).
    fn torque_planner(&self, config: Config) -> Result<Option<MotionPlanner<'_>>, MotionError> {
        match &self.torque_limits {
            Some(t) if self.motion.torque_policy == ps_motion::SpeedPolicy::SlowDown => {
                Ok(Some(self.planner(config)?.with_torque_limits(t)?))
            }
            _ => Ok(None),
        }
    }

    /// Arguments that do not fit the robot (a workspace of another scenario).
    fn input_rejection(stage: Stage, e: &impl std::fmt::Display) -> Rejection {
        Rejection {
            stage,
            code: "invalid_input",
            detail: e.to_string(),
        }
    }

    fn path_rejection(stage: Stage, f: &PathFailure) -> Rejection {
        Rejection {
            stage,
            code: f.code(),
            detail: f.detail(),
        }
    }

    fn collision_rejection(&self, stage: Stage, contact: &Contact, what: String) -> Rejection {
        Rejection {
            stage,
            code: "collision",
            detail: format!("{} {what}", self.collision.describe(contact)),
        }
    }

    /// The feasibility checks, without the energy: the capsule, the quick check, then the full
    /// check (the timed path is left in `ws.motion`).
    pub fn check(&self, planner: &MotionPlanner<'_>, wobj_in_base: &Pose, ws: &mut Workspace) -> Result<(), Rejection> {
        self.capsule_check(wobj_in_base)?;
        self.quick_check(planner, wobj_in_base, ws)?;
        self.full_check(planner, wobj_in_base, ws)
    }

    /// The targets' TCP positions in the work-object frame (m), absolute joint targets (MoveAbsJ:
    /// placed per placement, reachable wherever the work object is) left out.
    pub fn target_offsets(&self) -> Vec<nalgebra::Vector3<f64>> {
        self.path_spec
            .targets
            .iter()
            .filter(|t| t.move_kind.absolute_joints().is_none())
            .map(|t| t.tcp_in_wobj.translation)
            .collect()
    }

    /// Stage 1: every target of the path lies inside the reach capsule. The capsule is convex and
    /// the path (lines and corner blends between targets) lies in the targets' convex hull, so
    /// this admits exactly the placements whose whole path is inside.
    #[inline]
    pub fn capsule_check(&self, wobj_in_base: &Pose) -> Result<(), Rejection> {
        // An absolute joint target is reachable by definition (its joint values are checked
        // against the limits when the module is read): only robtargets are tested.
        for t in self
            .path_spec
            .targets
            .iter()
            .filter(|t| t.move_kind.absolute_joints().is_none())
        {
            let p = wobj_in_base.transform_point(&t.tcp_in_wobj.translation);
            if !self.capsule.contains(&p) {
                return Err(Rejection {
                    stage: Stage::Capsule,
                    code: "outside_capsule",
                    detail: format!(
                        "target {} at ({:.4}, {:.4}, {:.4}) m is outside the reach capsule",
                        t.name, p.x, p.y, p.z
                    ),
                });
            }
        }
        Ok(())
    }

    /// Stage 2: IK and collision at `quick_points` points spread evenly along the path. Each point
    /// takes any turn within limits (no tracking between sparse points), so this stage never
    /// rejects what the full check would accept for a turn choice. A path with absolute joint
    /// targets (MoveAbsJ) skips it: its geometry depends on the placement, and the full check
    /// places it.
    pub fn quick_check(
        &self,
        planner: &MotionPlanner<'_>,
        wobj_in_base: &Pose,
        ws: &mut Workspace,
    ) -> Result<(), Rejection> {
        if self.path_spec.has_absolute_joints() {
            return Ok(());
        }
        let n = self.quick_points.max(2);
        ws.seed.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..n {
            let s = self.path.length * k as f64 / (n - 1) as f64;
            if self.path.in_joint_move(s) {
                // The TCP leaves the straight line there: the full check times the joints.
                continue;
            }
            planner
                .solve_at(wobj_in_base, s, k, &ws.seed, false, &mut ws.q)
                .map_err(|f| Self::path_rejection(Stage::Quick, &f))?;
            let contact = self
                .collision
                .check(&self.chain, &ws.q, &mut ws.collision)
                .map_err(|e| Self::input_rejection(Stage::Quick, &e))?;
            if let Some(c) = contact {
                return Err(self.collision_rejection(
                    Stage::Quick,
                    &c,
                    format!("at quick-check point {k} (s = {:.4} m)", ps_model::decimal::Fixed(s)),
                ));
            }
            ws.seed.copy_from_slice(&ws.q);
        }
        Ok(())
    }

    /// Stage 3: the timed path (IK in one configuration, joint limits, joint speeds, jumps), then
    /// collision at every controller sample. The timed path is left in `ws.motion`.
    pub fn full_check(
        &self,
        planner: &MotionPlanner<'_>,
        wobj_in_base: &Pose,
        ws: &mut Workspace,
    ) -> Result<(), Rejection> {
        self.plan(planner, wobj_in_base, ws)?;
        self.collision_along(ws)
    }

    /// Collision at every controller sample of the timed path in `ws.motion`: the first sample in
    /// contact is rejected, the same sample and contact as [`Self::collision_at_every_sample`]
    /// finds. The sweep ([`CollisionModel::sweep_next`]) proves most samples clear from a few
    /// anchor samples (each distance the check tests, bounded at an anchor, stays clear while the
    /// bodies' motion margin from there stays below it); only the samples it cannot clear are
    /// checked, in order, as in [`Self::collision_at_every_sample`].
    ///
    /// [`CollisionModel::sweep_next`]: ps_collision::CollisionModel::sweep_next
    pub fn collision_along(&self, ws: &mut Workspace) -> Result<(), Rejection> {
        // Side branches driven by <mimic> turn about their own joints: the motion margin does not
        // bound them, so such a robot is checked at every sample.
        if !self.collision.sweepable() {
            return self.collision_at_every_sample(ws);
        }
        let n = ws.motion.samples();
        let input = |e| Self::input_rejection(Stage::Full, &e);
        // The samples' joint values, one row per sample (a workspace of another robot is an
        // input error, as `check` says).
        let rows = n * self.chain.dof();
        let q_samples = ws.motion.q.get(..rows).unwrap_or(&ws.motion.q);
        self.collision
            .sweep_begin(q_samples, &mut ws.collision)
            .map_err(input)?;
        let mut k = 0;
        loop {
            let q_samples = ws.motion.q.get(..rows).unwrap_or(&ws.motion.q);
            k = self
                .collision
                .sweep_next(&self.chain, k, q_samples, &mut ws.collision)
                .map_err(input)?;
            if k >= n {
                return Ok(());
            }
            self.collision_at(ws, k)?;
            k += 1;
        }
    }

    /// Collision at sample `k` of the timed path in `ws.motion`.
    fn collision_at(&self, ws: &mut Workspace, k: usize) -> Result<(), Rejection> {
        let contact = self
            .collision
            .check(&self.chain, ws.motion.sample(k).0, &mut ws.collision)
            .map_err(|e| Self::input_rejection(Stage::Full, &e))?;
        if let Some(c) = contact {
            let what = format!(
                "at sample {k} (t = {:.3} s, s = {:.4} m)",
                ws.motion.t[k], ws.motion.s[k]
            );
            return Err(self.collision_rejection(Stage::Full, &c, what));
        }
        Ok(())
    }

    /// The reference of [`Self::collision_along`] (for tests): the two-stage check at every
    /// controller sample of the timed path in `ws.motion`, in order.
    pub fn collision_at_every_sample(&self, ws: &mut Workspace) -> Result<(), Rejection> {
        (0..ws.motion.samples()).try_for_each(|k| self.collision_at(ws, k))
    }

    /// The energy of the timed path in `ws.motion` (left by [`Scenario::full_check`]), with the
    /// motors' torque limits: when the path planned without them needs more than `limit_margin` of
    /// a motor's peak torque, it is timed again within them (`--on-torque-limit slow-down`, whose
    /// extra inverse dynamics at every timing node is spent only where a limit binds) and checked
    /// for collision again; under `reject` it is refused ([`Scenario::torque_check`]). `ws.motion`
    /// holds the final timed path.
    pub fn settle(&self, config: Config, wobj_in_base: &Pose, ws: &mut Workspace) -> Result<EnergySummary, Rejection> {
        self.setup.robot.require_mass_properties().map_err(|e| Rejection {
            stage: Stage::Energy,
            code: "invalid_input",
            detail: e.to_string(),
        })?;
        let s = self.energy_summary(ws).map_err(|e| Rejection::energy_failure(&e))?;
        let over = (0..s.peak_motor_torque_nm.len()).any(|i| {
            self.power
                .torque_ratings(i)
                .is_some_and(|(_, peak)| s.peak_motor_torque_nm[i] > self.motion.limit_margin * peak)
        });
        if !over {
            return Ok(s);
        }
        let Some(planner) = self
            .torque_planner(config)
            .map_err(|e| Self::input_rejection(Stage::Full, &e))?
        else {
            self.torque_check(&s)?;
            return Ok(s);
        };
        self.plan(&planner, wobj_in_base, ws)?;
        self.collision_along(ws)?;
        self.energy_summary(ws).map_err(|e| Rejection::energy_failure(&e))
    }

    /// Under `--on-torque-limit reject`, a simulated path that needs more than a motor's peak
    /// torque is infeasible (`torque_limit`). (Under slow-down the timing kept it within.)
    pub fn torque_check(&self, s: &EnergySummary) -> Result<(), Rejection> {
        if self.motion.torque_policy != ps_motion::SpeedPolicy::Reject {
            return Ok(());
        }
        for (i, &peak) in s.peak_motor_torque_nm.iter().enumerate() {
            if let Some((_, limit)) = self.power.torque_ratings(i).filter(|&(_, limit)| peak > limit) {
                return Err(Rejection {
                    stage: Stage::Energy,
                    code: "torque_limit",
                    detail: format!(
                        "axis {} needs {peak:.3} N·m at the motor, above its peak torque {limit} N·m",
                        i + 1
                    ),
                });
            }
        }
        Ok(())
    }

    /// Simulates the energy of the timed path in `ws.motion` (left there by [`Scenario::full_check`])
    /// and measures its utilisation: the result of a feasible placement in `config`.
    pub fn feasible(&self, config: Config, wobj_in_base: &Pose, ws: &mut Workspace) -> Result<Feasible, Rejection> {
        let s = self.settle(config, wobj_in_base, ws)?;
        let n = self.setup.robot.dof();
        let rows = (ws.motion.samples() * n).min(ws.motion.q.len()).min(ws.motion.qd.len());
        let (q, qd) = (&ws.motion.q[..rows], &ws.motion.qd[..rows]);
        let (joint_speed, min_q5) = speed_and_wrist_utilisation(&self.limits.speed, n, q, qd, &mut ws.peak_speed);
        let torque = (0..n)
            .map(|i| {
                self.power
                    .torque_ratings(i)
                    .map(|(_, peak)| s.peak_motor_torque_nm[i] / peak)
            })
            .try_fold(0.0f64, |m, u| u.map(|u| m.max(u)));
        Ok(Feasible {
            config,
            energy_j: s.energy_j,
            energy_axis_j: s.energy_axis_j,
            peak_power_w: s.peak_power_w,
            mean_power_w: s.mean_power_w,
            cycle_time_s: s.duration_s,
            standby_energy_j: s.standby_energy_j,
            utilisation: Utilisation {
                min_abs_q5_deg: (n == 6).then(|| min_q5.to_degrees()),
                joint_speed,
                torque,
            },
        })
    }

    /// [`Self::energy`] without a look at each sample ([`EnergyWorkspace::integrate_samples`]:
    /// the same summary, bit for bit, with the integration on the lanes).
    pub fn energy_summary(&self, ws: &mut Workspace) -> Result<EnergySummary, DynamicsError> {
        ws.energy.reset();
        let motion = &ws.motion;
        ws.energy
            .integrate_samples(&self.dynamics, &self.power, motion.samples(), |k| {
                let (q, qd, qdd) = motion.sample(k);
                (motion.t[k], q, qd, qdd)
            });
        ws.energy.summary(&self.power)
    }

    /// Integrates the energy of the timed path in `ws.motion`; `each` sees every sample up to the
    /// first failure. A NaN or infinity anywhere in the physics is the error, never a summary.
    pub fn energy(
        &self,
        ws: &mut Workspace,
        mut each: impl FnMut(usize, &MotionWorkspace, &SampleOutput),
    ) -> Result<EnergySummary, DynamicsError> {
        ws.energy.reset();
        let motion = &ws.motion;
        ws.energy.push_samples(
            &self.dynamics,
            &self.power,
            motion.samples(),
            |k| {
                let (q, qd, qdd) = motion.sample(k);
                (motion.t[k], q, qd, qdd)
            },
            |k, out| each(k, motion, out),
        );
        ws.energy.summary(&self.power)
    }
}

/// The highest |qd_i| / speed limit_i over the samples (rows of `n` values of `q` and `qd`) and
/// the axes, and the smallest |q5| (rad; infinity unless the arm has 6 axes). Each axis's highest
/// |qd_i| first (in `peak`), then one division per axis: a correctly rounded division by a
/// positive number is monotone, so the quotient of the highest speed is the highest quotient,
/// the bits of [`speed_and_wrist_utilisation_per_sample`] (tested); an axis whose limit is not
/// positive takes that per-sample form. Measured (callgrind, the 100 mm scan): the loop's six
/// divisions per sample were most of `Scenario::feasible`'s own 2 % of the scan.
fn speed_and_wrist_utilisation(
    speed_limits: &[f64],
    n: usize,
    q: &[f64],
    qd: &[f64],
    peak: &mut Vec<f64>,
) -> (f64, f64) {
    let mut min_q5 = f64::INFINITY;
    if n == 0 {
        return (0.0, min_q5);
    }
    peak.clear();
    peak.resize(n, 0.0);
    for row in qd.chunks_exact(n) {
        for (m, v) in peak.iter_mut().zip(row) {
            *m = m.max(v.abs());
        }
    }
    if n == 6 {
        for row in q.chunks_exact(n) {
            min_q5 = min_q5.min(row[4].abs());
        }
    }
    let mut joint_speed: f64 = 0.0;
    for (i, (m, limit)) in peak.iter().zip(speed_limits).enumerate() {
        if *limit > 0.0 {
            joint_speed = joint_speed.max(m / limit);
        } else {
            for row in qd.chunks_exact(n) {
                joint_speed = joint_speed.max(row[i].abs() / limit);
            }
        }
    }
    (joint_speed, min_q5)
}

/// The reference of [`speed_and_wrist_utilisation`]: a division per sample and axis, in
/// sample order (the loop `Scenario::feasible` had).
#[cfg(test)]
fn speed_and_wrist_utilisation_per_sample(speed_limits: &[f64], n: usize, q: &[f64], qd: &[f64]) -> (f64, f64) {
    let mut joint_speed: f64 = 0.0;
    let mut min_q5 = f64::INFINITY;
    for (q, qd) in q.chunks_exact(n).zip(qd.chunks_exact(n)) {
        for (v, limit) in qd.iter().zip(speed_limits) {
            joint_speed = joint_speed.max(v.abs() / limit);
        }
        if n == 6 {
            min_q5 = min_q5.min(q[4].abs());
        }
    }
    (joint_speed, min_q5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::SmallRng, Rng, SeedableRng};

    /// Random speeds (some zero, NaN or infinite) against limits that are positive, infinite,
    /// zero, negative or NaN, for 6 axes and others: the bits of the per-sample divisions.
    #[test]
    fn speed_utilisation_per_axis_gives_the_bits_of_the_per_sample_divisions() {
        let mut rng = SmallRng::seed_from_u64(7);
        let mut peak = Vec::new();
        for round in 0..2_000 {
            let n = [6, 6, 6, 1, 7][round % 5];
            let samples = rng.random_range(0..300);
            let value = |rng: &mut SmallRng| match rng.random_range(0..40) {
                0 => 0.0,
                1 => -0.0,
                2 if round % 3 == 0 => f64::NAN,
                3 if round % 3 == 1 => f64::INFINITY,
                _ => rng.random_range(-3.0..3.0),
            };
            let q: Vec<f64> = (0..samples * n).map(|_| value(&mut rng)).collect();
            let qd: Vec<f64> = (0..samples * n).map(|_| value(&mut rng)).collect();
            let limits: Vec<f64> = (0..n)
                .map(|_| match rng.random_range(0..30) {
                    0 => 0.0,
                    1 => -1.5,
                    2 => f64::NAN,
                    3 => f64::INFINITY,
                    _ => rng.random_range(0.5..7.0),
                })
                .collect();
            let got = speed_and_wrist_utilisation(&limits, n, &q, &qd, &mut peak);
            let want = speed_and_wrist_utilisation_per_sample(&limits, n, &q, &qd);
            assert_eq!(
                (got.0.to_bits(), got.1.to_bits()),
                (want.0.to_bits(), want.1.to_bits()),
                "round {round}: {got:?} against {want:?}, limits {limits:?}"
            );
        }
    }
}
