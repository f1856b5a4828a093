//! Everything fixed during a scan (robot, tool, drives, path, options), and the evaluation of one
//! placement: motion timing, inverse dynamics, drive model, energy.

use ps_dynamics::{DynamicsModel, EnergySummary, EnergyWorkspace, PowerModel, SampleOutput};
use ps_kinematics::ArmIk;
use ps_model::{Pose, RobotSetup};
use ps_motion::{GeometricPath, JointLimits, MotionOptions, MotionPlanner, MotionWorkspace, PathFailure, PathSpec};

/// The immutable description of one scan (or one placement): shared by all threads.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub setup: RobotSetup,
    pub path_spec: PathSpec,
    pub path: GeometricPath,
    pub ik: ArmIk,
    pub limits: JointLimits,
    pub dynamics: DynamicsModel,
    pub power: PowerModel,
    pub motion: MotionOptions,
    pub tcp_in_flange: Pose,
}

/// Per-thread scratch of [`Scenario::simulate`].
#[derive(Clone, Debug)]
pub struct Workspace {
    pub motion: MotionWorkspace,
    pub energy: EnergyWorkspace,
}

impl Scenario {
    pub fn new(setup: RobotSetup, path_spec: PathSpec, power: PowerModel, motion: MotionOptions) -> Scenario {
        let path = GeometricPath::new(&path_spec);
        let ik = ArmIk::for_robot(&setup.robot);
        let limits = JointLimits::new(&setup.robot, setup.drives.as_ref());
        let dynamics = DynamicsModel::new(&setup.robot, setup.tool.as_ref());
        let tcp_in_flange = setup.tcp_in_flange();
        Scenario {
            setup,
            path_spec,
            path,
            ik,
            limits,
            dynamics,
            power,
            motion,
            tcp_in_flange,
        }
    }

    pub fn workspace(&self) -> Workspace {
        Workspace {
            motion: MotionWorkspace::default(),
            energy: EnergyWorkspace::new(&self.dynamics),
        }
    }

    pub fn planner(&self) -> MotionPlanner<'_> {
        MotionPlanner::new(
            &self.path,
            &self.ik,
            &self.limits,
            &self.tcp_in_flange,
            self.motion.clone(),
        )
    }

    /// Times the path at `wobj_in_base` and integrates its energy; `each` sees every sample.
    pub fn simulate(
        &self,
        planner: &MotionPlanner<'_>,
        wobj_in_base: &Pose,
        ws: &mut Workspace,
        mut each: impl FnMut(usize, &MotionWorkspace, &SampleOutput),
    ) -> Result<EnergySummary, PathFailure> {
        planner.plan(wobj_in_base, &mut ws.motion)?;
        ws.energy.reset();
        for k in 0..ws.motion.samples() {
            let (q, qd, qdd) = ws.motion.sample(k);
            ws.energy.push(&self.dynamics, &self.power, ws.motion.t[k], q, qd, qdd);
            each(k, &ws.motion, &ws.energy.out);
        }
        Ok(ws.energy.summary(&self.power))
    }
}
