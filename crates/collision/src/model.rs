//! The collision model of a robot with its tool in a cell, and the two-stage check of one joint
//! configuration: OBB pairs first (inflated by the clearance, so the stage is conservative), the
//! detailed parry3d test only for overlapping OBB pairs.
//!
//! Frames: robot bodies move with the FK body frames; the tool is fixed to the last body through
//! the flange; the floor and the cell's obstacles are in the robot base frame.

use crate::cell::Cell;
use crate::obb::{self, Obb};
use crate::shape::{build, to_parry, PlacedShape};
use parry3d_f64::math::{Pose as PPose, Vector as PVec};
use ps_kinematics::KinematicsError;
use ps_model::{BranchParent, InputError, JointKind, Pose, Robot, Tool};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One rigid body that can collide.
#[derive(Clone, Debug)]
pub struct CollisionBody {
    pub name: String,
    /// Index of the frame it moves with: `0..=dof` an FK body frame (0 = base), `dof + 1 + s`
    /// the robot's side branch `s` (driven by `<mimic>`).
    pub frame: usize,
    pub shapes: Vec<PlacedShape>,
    pub obb: Obb,
    /// True for the tool (it collides with every link except the flange link).
    pub is_tool: bool,
    /// Per joint (0-based), a bound (m per rad, or 1 for a prismatic joint) on how fast any point
    /// of the body's OBB moves per unit of that joint's motion, for any configuration; zero for
    /// the joints after the body's frame. See [`CollisionModel::motion_margins`].
    pub lever_arm_m: Vec<f64>,
}

/// A fixed obstacle of the cell (base frame).
#[derive(Clone, Debug)]
pub struct Obstacle {
    pub name: String,
    pub shapes: Vec<PlacedShape>,
    pub obb: Obb,
    /// The OBB's box frame in the base frame (parry form).
    pub obb_pose: PPose,
}

/// A pair of robot bodies that is never checked, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DisabledPair {
    pub a: String,
    pub b: String,
    /// `adjacent`, `never` (never in contact over the sampled configurations) or `always`.
    pub reason: String,
}

/// What collides.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Contact {
    /// Two robot bodies (indices into [`CollisionModel::bodies`]).
    SelfPair(usize, usize),
    /// A robot body and the floor.
    Floor(usize),
    /// A robot body and an obstacle (index into [`CollisionModel::obstacles`]).
    Obstacle(usize, usize),
}

/// The immutable collision model, shared by threads.
#[derive(Clone, Debug)]
pub struct CollisionModel {
    pub bodies: Vec<CollisionBody>,
    /// Self-collision pairs that are checked, in a fixed order.
    pub pairs: Vec<(usize, usize)>,
    pub disabled: Vec<DisabledPair>,
    pub obstacles: Vec<Obstacle>,
    /// Floor height in the base frame, if the cell has a floor.
    pub floor_z: Option<f64>,
    /// Safety margin (m): bodies closer than this collide.
    pub clearance: f64,
    dof: usize,
    /// The robot's side branches driven by `<mimic>`, parents first (empty for most robots).
    sides: Vec<SideFrame>,
    /// `|z × axis 1|` in the base frame for a revolute first joint (0 when it is vertical), else
    /// 1: the share of a point's motion about axis 1 that can be vertical (see the sweep).
    pub(crate) first_axis_tilt: f64,
}

/// How a side branch's frame follows the chain: `parent_frame ∘ origin ∘ motion(m q[driver] + o)`.
#[derive(Clone, Debug)]
struct SideFrame {
    /// A frame index as in [`CollisionBody::frame`], always below this branch's own.
    parent_frame: usize,
    branch: ps_model::SideBranch,
}

/// Counters of the two stages.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CollisionStats {
    pub configurations: u64,
    /// Configurations decided by the OBB stage alone (no detailed test run).
    pub resolved_by_obb: u64,
    pub obb_tests: u64,
    pub detailed_tests: u64,
}

/// Per-thread scratch of [`CollisionModel::check`].
#[derive(Clone, Debug)]
pub struct CollisionData {
    pub body_in_base: Vec<Pose>,
    /// Frame of every side branch in the base frame, set per configuration from `q`.
    side_in_base: Vec<Pose>,
    pub stats: CollisionStats,
    /// Box frame of every body's OBB in the base frame, set per configuration.
    pub(crate) obb_world: Vec<Pose>,
    /// The same in parry's form, converted only for boxes that reach the SAT test.
    obb_pose: Vec<PPose>,
    obb_pose_ready: Vec<bool>,
    /// Scratch of the sweep along a sampled motion ([`CollisionModel::sweep_next`]).
    pub(crate) sweep: crate::sweep::SweepData,
}

impl CollisionModel {
    /// Builds the model of `robot` (+ `tool`) in `cell`, with the allowed-collision pairs `disabled`
    /// (adjacent pairs are always added).
    pub fn new(
        robot: &Robot,
        tool: Option<&Tool>,
        cell: &Cell,
        disabled: &[DisabledPair],
        clearance: f64,
    ) -> Result<CollisionModel, InputError> {
        let mut bodies = Vec::new();
        let side_bodies = robot.side_branches.iter().map(|s| &s.body);
        for (k, b) in robot.bodies.iter().chain(side_bodies).enumerate() {
            let shapes = b
                .collision
                .iter()
                .map(|c| build(c, &format!("link '{}' <collision>", b.name())))
                .collect::<Result<Vec<_>, _>>()?;
            if let Some(obb) = obb::fit(&shapes) {
                bodies.push(CollisionBody {
                    name: b.name().to_string(),
                    frame: k,
                    // A side branch turns about its own joint too, which the chain's lever arms
                    // do not bound: unbounded (see `sweepable`).
                    lever_arm_m: if k < robot.bodies.len() {
                        lever_arms(robot, k, &obb)
                    } else {
                        vec![f64::INFINITY; robot.joints.len()]
                    },
                    shapes,
                    obb,
                    is_tool: false,
                });
            }
        }
        let chain_frames = robot.bodies.len();
        let sides: Vec<SideFrame> = robot
            .side_branches
            .iter()
            .map(|s| SideFrame {
                parent_frame: match s.parent {
                    BranchParent::Body(k) => k,
                    BranchParent::Branch(p) => chain_frames + p,
                },
                branch: s.clone(),
            })
            .collect();
        if let Some(t) = tool {
            let n = robot.dof();
            let shapes = t
                .collision
                .iter()
                .map(|c| {
                    let mut c = c.clone();
                    c.shape_in_body = robot.tip_in_last_body.compose(&c.shape_in_body);
                    build(&c, &format!("tool '{}' collision", t.name))
                })
                .collect::<Result<Vec<_>, _>>()?;
            if let Some(obb) = obb::fit(&shapes) {
                bodies.push(CollisionBody {
                    name: "tool".into(),
                    frame: n,
                    lever_arm_m: lever_arms(robot, n, &obb),
                    shapes,
                    obb,
                    is_tool: true,
                });
            }
        }
        let mut all_disabled: Vec<DisabledPair> = Vec::new();
        for k in 1..robot.bodies.len() {
            all_disabled.push(DisabledPair {
                a: robot.bodies[k - 1].name().into(),
                b: robot.bodies[k].name().into(),
                reason: "adjacent".into(),
            });
        }
        // A side branch touches what it hangs from at its joint, as chain neighbours do.
        let frame_name = |k: usize| match k.checked_sub(chain_frames) {
            None => robot.bodies[k].name(),
            Some(s) => robot.side_branches[s].body.name(),
        };
        for (s, side) in sides.iter().enumerate() {
            all_disabled.push(DisabledPair {
                a: frame_name(side.parent_frame).into(),
                b: frame_name(chain_frames + s).into(),
                reason: "adjacent".into(),
            });
        }
        for d in disabled {
            if !all_disabled.iter().any(|x| same_pair(x, &d.a, &d.b)) {
                all_disabled.push(d.clone());
            }
        }
        let mut pairs = Vec::new();
        for i in 0..bodies.len() {
            for j in i + 1..bodies.len() {
                let (a, b) = (&bodies[i], &bodies[j]);
                let skip = if a.is_tool || b.is_tool {
                    // The tool is fixed to the flange link; it may touch every other link.
                    let other = if a.is_tool { b } else { a };
                    other.frame == robot.dof()
                } else {
                    a.frame == b.frame || all_disabled.iter().any(|d| same_pair(d, &a.name, &b.name))
                };
                if !skip {
                    pairs.push((i, j));
                }
            }
        }
        let obstacles = cell
            .obstacles
            .iter()
            .map(|o| {
                let shapes = vec![build(&o.spec, &format!("obstacle '{}'", o.name))?];
                let obb = obb::fit(&shapes).expect("one shape");
                let obb_pose = obb::posed(&obb, &Pose::IDENTITY);
                Ok(Obstacle {
                    name: o.name.clone(),
                    shapes,
                    obb,
                    obb_pose,
                })
            })
            .collect::<Result<Vec<_>, InputError>>()?;
        Ok(CollisionModel {
            bodies,
            pairs,
            disabled: all_disabled,
            obstacles,
            floor_z: cell.floor_z,
            clearance,
            dof: robot.dof(),
            sides,
            first_axis_tilt: match robot.joints.first() {
                Some(j) if j.kind == JointKind::Revolute => {
                    let axis = j.origin_in_parent.rotation * j.axis.vector().normalize();
                    nalgebra::Vector3::z().cross(&axis).norm().min(1.0)
                }
                _ => 1.0,
            },
        })
    }

    pub fn new_data(&self) -> CollisionData {
        CollisionData {
            body_in_base: vec![Pose::IDENTITY; self.dof + 1],
            side_in_base: vec![Pose::IDENTITY; self.sides.len()],
            stats: CollisionStats::default(),
            obb_world: vec![Pose::IDENTITY; self.bodies.len()],
            obb_pose: vec![PPose::IDENTITY; self.bodies.len()],
            obb_pose_ready: vec![false; self.bodies.len()],
            sweep: Default::default(),
        }
    }

    /// Name of what a contact involves, e.g. `link_5 x floor`.
    pub fn describe(&self, c: &Contact) -> String {
        match c {
            Contact::SelfPair(a, b) => format!("{} x {}", self.bodies[*a].name, self.bodies[*b].name),
            Contact::Floor(a) => format!("{} x floor", self.bodies[*a].name),
            Contact::Obstacle(a, o) => format!("{} x {}", self.bodies[*a].name, self.obstacles[*o].name),
        }
    }

    #[inline]
    fn obb_in_base(&self, data: &CollisionData, i: usize) -> Pose {
        let b = &self.bodies[i];
        self.frame_in_base(data, b.frame).compose(&b.obb.box_in_body)
    }

    /// Frame `k` (see [`CollisionBody::frame`]) in the base frame, as posed in `data`.
    #[inline]
    fn frame_in_base<'d>(&self, data: &'d CollisionData, k: usize) -> &'d Pose {
        if k <= self.dof {
            &data.body_in_base[k]
        } else {
            &data.side_in_base[k - self.dof - 1]
        }
    }

    /// Places the side branches driven by `<mimic>` for joint values `q`, from the chain's body
    /// frames already in `data.body_in_base` (nothing to do for a robot without side branches).
    /// [`KinematicsError::WrongLength`] unless `q` has one value per joint.
    pub fn pose_side_branches(&self, q: &[f64], data: &mut CollisionData) -> Result<(), KinematicsError> {
        if q.len() != self.dof {
            return Err(KinematicsError::WrongLength {
                what: "q",
                expected: self.dof,
                got: q.len(),
            });
        }
        for (s, side) in self.sides.iter().enumerate() {
            let b = &side.branch;
            let at_zero = self.frame_in_base(data, side.parent_frame).compose(&b.origin_in_parent);
            data.side_in_base[s] = at_zero.compose(&b.motion(b.joint_value(q)));
        }
        Ok(())
    }

    /// Places every body's OBB for the configuration in `data.body_in_base`.
    #[inline]
    pub(crate) fn pose_boxes(&self, data: &mut CollisionData) {
        for (i, b) in self.bodies.iter().enumerate() {
            data.obb_world[i] = self.frame_in_base(data, b.frame).compose(&b.obb.box_in_body);
            data.obb_pose_ready[i] = false;
        }
    }

    /// Body `i`'s box frame in parry's form (converted once per configuration).
    #[inline]
    fn parry_box(&self, data: &mut CollisionData, i: usize) -> PPose {
        if !data.obb_pose_ready[i] {
            data.obb_pose[i] = to_parry(&data.obb_world[i]);
            data.obb_pose_ready[i] = true;
        }
        data.obb_pose[i]
    }

    /// Coarse stage between bodies `i` and `j` of the posed configuration.
    #[inline]
    fn boxes_overlap(&self, data: &mut CollisionData, i: usize, j: usize) -> bool {
        self.boxes_overlap_by(data, i, j, 0.5 * self.clearance)
    }

    /// [`Self::boxes_overlap`] with each box inflated by `m` (m).
    #[inline]
    fn boxes_overlap_by(&self, data: &mut CollisionData, i: usize, j: usize, m: f64) -> bool {
        let (a, b) = (&self.bodies[i].obb, &self.bodies[j].obb);
        let (a_world, b_world) = (&data.obb_world[i], &data.obb_world[j]);
        if obb::spheres_apart(a, &a_world.translation, b, &b_world.translation, m) {
            return false;
        }
        // Most boxes that get this far are still clearly apart: the same verdict as the SAT
        // below, without converting the poses to parry's form.
        if obb::surely_apart(a, a_world, b, b_world, m) {
            return false;
        }
        let (pa, pb) = (self.parry_box(data, i), self.parry_box(data, j));
        obb::sat_overlap(a, &pa, b, &pb, m)
    }

    /// Coarse stage between body `i` and obstacle `o`.
    #[inline]
    fn box_overlaps_obstacle(&self, data: &mut CollisionData, i: usize, o: usize) -> bool {
        self.box_overlaps_obstacle_by(data, i, o, 0.5 * self.clearance)
    }

    /// [`Self::box_overlaps_obstacle`] with both boxes inflated by `m` (m).
    #[inline]
    fn box_overlaps_obstacle_by(&self, data: &mut CollisionData, i: usize, o: usize, m: f64) -> bool {
        let (a, ob) = (&self.bodies[i].obb, &self.obstacles[o]);
        if obb::spheres_apart(
            a,
            &data.obb_world[i].translation,
            &ob.obb,
            &ob.obb.box_in_body.translation,
            m,
        ) {
            return false;
        }
        let pa = self.parry_box(data, i);
        obb::sat_overlap(a, &pa, &ob.obb, &ob.obb_pose, m)
    }

    /// The first contact at joint values `q` (fixed order: floor, obstacles, self pairs), or None.
    /// `chain` is the robot's FK; [`KinematicsError::WrongLength`] when `q` or `data` do not fit it.
    pub fn check(
        &self,
        chain: &ps_kinematics::Chain,
        q: &[f64],
        data: &mut CollisionData,
    ) -> Result<Option<Contact>, KinematicsError> {
        chain.body_poses(q, &mut data.body_in_base)?;
        self.check_posed(q, data)
    }

    /// As [`check`](Self::check) with `data.body_in_base` already set from `q` (`q` places the
    /// side branches driven by `<mimic>`).
    pub fn check_posed(&self, q: &[f64], data: &mut CollisionData) -> Result<Option<Contact>, KinematicsError> {
        self.pose_side_branches(q, data)?;
        data.stats.configurations += 1;
        let detailed_before = data.stats.detailed_tests;
        let found = self.first_contact(data, false);
        if data.stats.detailed_tests == detailed_before {
            data.stats.resolved_by_obb += 1;
        }
        Ok(found)
    }

    /// The detailed stage alone on every pair (no OBB filter): the reference for tests.
    pub fn check_detailed_only(
        &self,
        chain: &ps_kinematics::Chain,
        q: &[f64],
        data: &mut CollisionData,
    ) -> Result<Option<Contact>, KinematicsError> {
        chain.body_poses(q, &mut data.body_in_base)?;
        self.pose_side_branches(q, data)?;
        Ok(self.first_contact(data, true))
    }

    fn first_contact(&self, data: &mut CollisionData, skip_obb: bool) -> Option<Contact> {
        let c = self.clearance;
        self.pose_boxes(data);
        if let Some(floor) = self.floor_z {
            for (i, b) in self.bodies.iter().enumerate() {
                if b.frame == 0 {
                    continue; // the base stands on the floor
                }
                data.stats.obb_tests += 1;
                if !skip_obb && b.obb.min_z(&data.obb_world[i]) >= floor + c {
                    continue;
                }
                data.stats.detailed_tests += 1;
                if self.lowest_point(data, i) < floor + c {
                    return Some(Contact::Floor(i));
                }
            }
        }
        for (o, obstacle) in self.obstacles.iter().enumerate() {
            for (i, b) in self.bodies.iter().enumerate() {
                data.stats.obb_tests += 1;
                if !skip_obb && !self.box_overlaps_obstacle(data, i, o) {
                    continue;
                }
                data.stats.detailed_tests += 1;
                if shapes_collide(
                    &b.shapes,
                    self.frame_in_base(data, b.frame),
                    &obstacle.shapes,
                    &Pose::IDENTITY,
                    c,
                ) {
                    return Some(Contact::Obstacle(i, o));
                }
            }
        }
        for &(i, j) in &self.pairs {
            let (a, b) = (&self.bodies[i], &self.bodies[j]);
            data.stats.obb_tests += 1;
            if !skip_obb && !self.boxes_overlap(data, i, j) {
                continue;
            }
            data.stats.detailed_tests += 1;
            if shapes_collide(
                &a.shapes,
                self.frame_in_base(data, a.frame),
                &b.shapes,
                self.frame_in_base(data, b.frame),
                c,
            ) {
                return Some(Contact::SelfPair(i, j));
            }
        }
        None
    }

    /// Joints of the robot.
    pub(crate) fn dof(&self) -> usize {
        self.dof
    }

    /// Whether [`clear_within`](Self::clear_within) can clear a stretch of motion: not with side
    /// branches driven by `<mimic>`, whose own rotation [`motion_margin`](Self::motion_margin)
    /// does not bound (check those robots at every configuration).
    pub fn sweepable(&self) -> bool {
        self.sides.is_empty()
    }

    /// How far (m) any point of body `i` can be from where it is at joint values `q` when the
    /// joints are anywhere within `dq_abs_rad` (per joint, rad or m) of `q`, in the base frame
    /// (`relative_to: None`) or in the frame of body `relative_to` (whose own joints and those
    /// before it then do not count): `Σ_j dq_abs_rad[j] · lever_arm_m[j]` over the joints from
    /// after `relative_to`'s frame up to body `i`'s.
    ///
    /// Why it holds: along the straight joint-space line from `q` to `q'`, a point `p` of a body
    /// moves with velocity `Σ_j q̇_j (z_j × (p - o_j))` (revolute joint `j` with unit axis `z_j`
    /// through `o_j`) plus `Σ_j q̇_j z_j` (prismatic); `|z_j × (p - o_j)| <= |p - o_j|`, which
    /// [`CollisionBody::lever_arm_m`] bounds for every configuration, so the path's length, and
    /// with it the displacement, is at most the sum. Relative to another body of the chain, the
    /// joints up to that body's frame move both rigidly together and leave their distance as it is.
    pub fn motion_margin(&self, i: usize, relative_to: Option<usize>, dq_abs_rad: &[f64]) -> f64 {
        let first = relative_to.map_or(0, |r| self.bodies[r].frame);
        self.bodies[i]
            .lever_arm_m
            .iter()
            .zip(dq_abs_rad)
            .skip(first)
            .map(|(r, d)| r * d)
            .sum()
    }

    /// True when no configuration with every joint within `dq_abs_rad[j]` (rad or m) of the
    /// configuration posed in `data.body_in_base` can be in contact: the check of
    /// [`check_posed`](Self::check_posed) with every distance threshold raised by how far what it
    /// involves can move ([`motion_margin`](Self::motion_margin): a body against the floor and
    /// the obstacles in the base frame, a pair of bodies one relative to the other). False means
    /// only that a contact cannot be ruled out. Why: a contact at a distance below the clearance
    /// after the bodies moved by at most their margins was within the clearance plus the margins
    /// before. One check at the centre of a stretch of motion thus clears the whole stretch.
    pub fn clear_within(&self, data: &mut CollisionData, dq_abs_rad: &[f64]) -> bool {
        if !self.sweepable() {
            return false;
        }
        let c = self.clearance;
        let moved =
            |i: usize, relative_to: Option<usize>| self.motion_margin(i, relative_to, dq_abs_rad) + MARGIN_SLACK_M;
        self.pose_boxes(data);
        if let Some(floor) = self.floor_z {
            for (i, b) in self.bodies.iter().enumerate() {
                if b.frame == 0 {
                    continue;
                }
                let reach = floor + c + moved(i, None);
                if b.obb.min_z(&data.obb_world[i]) > reach {
                    continue;
                }
                if self.lowest_point(data, i) <= reach {
                    return false;
                }
            }
        }
        for (o, obstacle) in self.obstacles.iter().enumerate() {
            for (i, b) in self.bodies.iter().enumerate() {
                let gap = c + moved(i, None);
                if !self.box_overlaps_obstacle_by(data, i, o, 0.5 * gap) {
                    continue;
                }
                if shapes_within(
                    &b.shapes,
                    &data.body_in_base[b.frame],
                    &obstacle.shapes,
                    &Pose::IDENTITY,
                    gap,
                ) {
                    return false;
                }
            }
        }
        for &(i, j) in &self.pairs {
            let (a, b) = (&self.bodies[i], &self.bodies[j]);
            // The body further along the chain moves relative to the other.
            let gap = c + if a.frame <= b.frame {
                moved(j, Some(i))
            } else {
                moved(i, Some(j))
            };
            if !self.boxes_overlap_by(data, i, j, 0.5 * gap) {
                continue;
            }
            if shapes_within(
                &a.shapes,
                &data.body_in_base[a.frame],
                &b.shapes,
                &data.body_in_base[b.frame],
                gap,
            ) {
                return false;
            }
        }
        true
    }

    /// Coarse stage for robot bodies `i` and `j` (poses in `data`): do their inflated OBBs overlap?
    pub fn obb_pair_overlaps(&self, data: &CollisionData, i: usize, j: usize) -> bool {
        let (a, b) = (&self.bodies[i], &self.bodies[j]);
        obb::overlap(
            &a.obb,
            &self.obb_in_base(data, i),
            &b.obb,
            &self.obb_in_base(data, j),
            0.5 * self.clearance,
        )
    }

    /// Coarse stage against the floor at `floor_z`: can body `i` be closer than the clearance?
    pub fn obb_reaches_floor(&self, data: &CollisionData, i: usize, floor_z: f64) -> bool {
        self.bodies[i].obb.min_z(&self.obb_in_base(data, i)) < floor_z + self.clearance
    }

    /// Detailed stage against the floor: the lowest point of body `i`'s shapes (base frame z).
    pub fn lowest_point(&self, data: &CollisionData, i: usize) -> f64 {
        let b = &self.bodies[i];
        let body = self.frame_in_base(data, b.frame);
        b.shapes
            .iter()
            .map(|s| {
                let pose = to_parry(&body.compose(&s.shape_in_body));
                s.shape
                    .as_support_map()
                    .expect("convex")
                    .support_point(&pose, PVec::new(0.0, 0.0, -1.0))
                    .z
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The frame body `i` moves with, in the base frame, as posed in `data` (by
    /// [`check`](Self::check), or by [`ps_kinematics::Chain::body_poses`] then
    /// [`pose_side_branches`](Self::pose_side_branches)).
    pub fn body_frame_in_base(&self, data: &CollisionData, i: usize) -> Pose {
        *self.frame_in_base(data, self.bodies[i].frame)
    }

    /// Index of the body named `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Whether robot bodies `i` and `j` are in contact (detailed test), for allowed-pair sampling.
    pub fn pair_in_contact(&self, data: &CollisionData, i: usize, j: usize) -> bool {
        let (a, b) = (&self.bodies[i], &self.bodies[j]);
        shapes_collide(
            &a.shapes,
            self.frame_in_base(data, a.frame),
            &b.shapes,
            self.frame_in_base(data, b.frame),
            self.clearance,
        )
    }
}

fn same_pair(d: &DisabledPair, a: &str, b: &str) -> bool {
    (d.a == a && d.b == b) || (d.a == b && d.b == a)
}

/// Detailed test: some shape of one set is closer than `clearance` to some shape of the other.
fn shapes_collide(a: &[PlacedShape], a_frame: &Pose, b: &[PlacedShape], b_frame: &Pose, clearance: f64) -> bool {
    for sa in a {
        let pa = to_parry(&a_frame.compose(&sa.shape_in_body));
        for sb in b {
            let pb = to_parry(&b_frame.compose(&sb.shape_in_body));
            let hit = if clearance > 0.0 {
                parry3d_f64::query::distance(&pa, &*sa.shape, &pb, &*sb.shape)
                    .map(|d| d.distance < clearance)
                    .unwrap_or(true)
            } else {
                parry3d_f64::query::intersection_test(&pa, &*sa.shape, &pb, &*sb.shape)
                    .map(|i| i.intersecting)
                    .unwrap_or(true)
            };
            if hit {
                return true;
            }
        }
    }
    false
}

/// Added to every margin of [`CollisionModel::clear_within`] (m): a contact exactly at the
/// inflated threshold is not ruled out by rounding.
pub(crate) const MARGIN_SLACK_M: f64 = 1e-9;

/// Some shape of one set is within `gap` (m, distance at most `gap`) of some shape of the other.
fn shapes_within(a: &[PlacedShape], a_frame: &Pose, b: &[PlacedShape], b_frame: &Pose, gap: f64) -> bool {
    a.iter().any(|sa| {
        let pa = to_parry(&a_frame.compose(&sa.shape_in_body));
        b.iter().any(|sb| {
            let pb = to_parry(&b_frame.compose(&sb.shape_in_body));
            parry3d_f64::query::distance(&pa, &*sa.shape, &pb, &*sb.shape)
                .map(|d| d.distance <= gap)
                .unwrap_or(true)
        })
    })
}

/// [`CollisionBody::lever_arm_m`] of a body moving with FK frame `frame` whose shapes lie in
/// `obb`: for joint `j <= frame`, the distance from joint `j`'s origin (on its axis) to any point
/// of the box is at most the lengths of the fixed offsets from joint `j` to the body's frame
/// (a prismatic joint in between adds its largest travel) plus the box's reach from the frame's
/// origin; a prismatic joint `j` itself moves every point by its own travel (1 m per m).
///
/// The body's own joint (`j == frame`, revolute) turns it about an axis fixed in its frame: there
/// the bound is the box's largest distance from that axis (at a corner: the distance from a line
/// is convex), no more than the reach from the origin and much less for a body stretched along
/// its axis (a tool about axis 6).
fn lever_arms(robot: &Robot, frame: usize, obb: &Obb) -> Vec<f64> {
    let reach_from_frame = obb.box_in_body.translation.norm() + obb.half_extents.norm();
    let h = obb.half_extents;
    let corners = (0..8).map(|c| {
        let sign = |bit: usize| if c & bit == 0 { 1.0 } else { -1.0 };
        obb.box_in_body
            .transform_point(&nalgebra::Vector3::new(sign(1) * h.x, sign(2) * h.y, sign(4) * h.z))
    });
    let own_axis_reach = match frame.checked_sub(1).map(|k| &robot.joints[k]) {
        Some(j) if j.kind == JointKind::Revolute => {
            let axis = j.axis.vector().normalize();
            corners.map(|p| axis.cross(&p).norm()).fold(0.0, f64::max)
        }
        _ => f64::INFINITY,
    };
    let joints = &robot.joints;
    let offset = |k: usize| {
        // Joint k (1-based): from body k-1's frame to body k's frame.
        let j = &joints[k - 1];
        let travel = match j.kind {
            JointKind::Revolute => 0.0,
            JointKind::Prismatic => j.lower.abs().max(j.upper.abs()),
        };
        j.origin_in_parent.translation.norm() + travel
    };
    (1..=joints.len())
        .map(|j| {
            if j > frame {
                0.0
            } else if joints[j - 1].kind == JointKind::Prismatic {
                1.0
            } else {
                // Joint j's origin is body j's frame origin; the offsets of joints j+1..=frame follow.
                let reach = (j + 1..=frame).map(offset).sum::<f64>() + reach_from_frame;
                if j == frame {
                    reach.min(own_axis_reach)
                } else {
                    reach
                }
            }
        })
        .collect()
}

/// Fewest random configurations [`sample_allowed_pairs`] accepts: with fewer, rare contacts go
/// unseen and their pairs are wrongly disabled as "never" in contact (0 samples disabled every pair).
pub const MIN_ALLOWED_PAIR_SAMPLES: u64 = 1_000;
/// Most random configurations [`sample_allowed_pairs`] accepts (about ten minutes of sampling).
pub const MAX_ALLOWED_PAIR_SAMPLES: u64 = 10_000_000;
/// Largest clearance (m) a collision model accepts: beyond it every pair is "always" in contact.
pub const MAX_CLEARANCE_M: f64 = 0.5;
/// Two clearances closer than this (m) are the same (the file stores the value in decimal).
const CLEARANCE_TOLERANCE_M: f64 = 1e-9;
/// Seed of the allowed-pair sampler: the same robot always gives the same file.
const ALLOWED_PAIRS_SEED: u64 = 0x2545_F491_4F6C_DD1D;

/// The errors of this crate's allowed-pair functions.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CollisionError {
    /// A bad input file: file, field, problem and fix.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A setting out of range (sample count, clearance).
    #[error("{0}")]
    Settings(String),
    /// The allowed-collision file was sampled at another clearance than the one in use: its
    /// "never in contact" pairs may touch at the new one. Resample (or regenerate the file).
    #[error(
        "{}: sampled at clearance {} m, the check uses {wanted_m} m; its pairs do not hold at another clearance\n  fix: run `placement-scan collision-pairs ROBOT.urdf --clearance-mm {}` (or use --clearance {})",
        file.display(),
        file_m,
        wanted_m * 1e3,
        file_m * 1e3
    )]
    ClearanceMismatch { file: PathBuf, file_m: f64, wanted_m: f64 },
    /// The robot's chain does not fit its collision data (a programming error, never a file's).
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}

/// Checks a clearance (m): finite, in `[0, MAX_CLEARANCE_M]`.
pub fn validate_clearance(clearance_m: f64) -> Result<(), CollisionError> {
    if clearance_m.is_finite() && (0.0..=MAX_CLEARANCE_M).contains(&clearance_m) {
        Ok(())
    } else {
        Err(CollisionError::Settings(format!(
            "clearance {} mm: give a safety margin between 0 and {} mm",
            clearance_m * 1e3,
            MAX_CLEARANCE_M * 1e3
        )))
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AllowedToml {
    samples: u64,
    clearance_m: f64,
    #[serde(default)]
    disabled: Vec<DisabledToml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DisabledToml {
    a: String,
    b: String,
    reason: String,
}

/// The allowed-collision file beside the URDF: `<stem>.collision.toml`.
pub fn allowed_pairs_path(urdf: &Path) -> PathBuf {
    let stem = urdf.file_stem().and_then(|s| s.to_str()).unwrap_or("robot");
    urdf.with_file_name(format!("{stem}.collision.toml"))
}

/// Loads an allowed-collision file, checks its link names against the robot and that it was
/// sampled at `clearance_m`, the clearance the check will use
/// ([`CollisionError::ClearanceMismatch`] otherwise: the caller resamples or asks for a new file).
pub fn load_allowed_pairs(path: &Path, robot: &Robot, clearance_m: f64) -> Result<Vec<DisabledPair>, CollisionError> {
    validate_clearance(clearance_m)?;
    let text = ps_model::error::read_text(path, "the allowed-collision file")?;
    let t: AllowedToml = ps_model::error::parse_toml(path, &text, "allowed-collision file")?;
    if !(t.clearance_m.is_finite() && (0.0..=MAX_CLEARANCE_M).contains(&t.clearance_m)) {
        return Err(InputError::new(
            path,
            "clearance_m",
            format!(
                "{} is not a clearance in metres in [0, {MAX_CLEARANCE_M}]",
                t.clearance_m
            ),
            "regenerate the file with `placement-scan collision-pairs ROBOT.urdf`",
        )
        .into());
    }
    if t.samples < MIN_ALLOWED_PAIR_SAMPLES {
        return Err(InputError::new(
            path,
            "samples",
            format!("{} samples are too few to find the pairs never in contact", t.samples),
            format!("regenerate the file with `placement-scan collision-pairs ROBOT.urdf --samples N` (N >= {MIN_ALLOWED_PAIR_SAMPLES})"),
        )
        .into());
    }
    if (t.clearance_m - clearance_m).abs() > CLEARANCE_TOLERANCE_M {
        return Err(CollisionError::ClearanceMismatch {
            file: path.to_path_buf(),
            file_m: t.clearance_m,
            wanted_m: clearance_m,
        });
    }
    let pairs: Result<Vec<DisabledPair>, InputError> = t
        .disabled
        .into_iter()
        .enumerate()
        .map(|(k, d)| {
            for name in [&d.a, &d.b] {
                if robot.body_of_link(name).is_none() {
                    return Err(InputError::new(
                        path,
                        format!("disabled[{k}]"),
                        format!("link '{name}' is not a body of the robot"),
                        "regenerate the file with `placement-scan collision-pairs ROBOT.urdf`",
                    ));
                }
            }
            Ok(DisabledPair {
                a: d.a,
                b: d.b,
                reason: d.reason,
            })
        })
        .collect();
    Ok(pairs?)
}

/// Finds the robot-body pairs that are never or always in contact over `samples` random
/// configurations within limits (deterministic), as MoveIt's setup assistant does; adjacent pairs
/// are reported too. The tool is not included (it is always checked).
pub fn sample_allowed_pairs(robot: &Robot, clearance: f64, samples: u64) -> Result<Vec<DisabledPair>, CollisionError> {
    validate_clearance(clearance)?;
    if !(MIN_ALLOWED_PAIR_SAMPLES..=MAX_ALLOWED_PAIR_SAMPLES).contains(&samples) {
        return Err(CollisionError::Settings(format!(
            "{samples} samples: give between {MIN_ALLOWED_PAIR_SAMPLES} and {MAX_ALLOWED_PAIR_SAMPLES} random configurations (fewer miss rare contacts and disable pairs that can collide)"
        )));
    }
    let model = CollisionModel::new(robot, None, &Cell::empty(), &[], clearance)?;
    let chain = ps_kinematics::Chain::new(robot);
    let mut data = model.new_data();
    let mut counts = vec![0u64; model.pairs.len()];
    let mut rng = ps_kinematics::sampling::seeded_rng(ALLOWED_PAIRS_SEED);
    // Multi-turn joints are sampled over two turns each way: the geometry repeats beyond.
    let lower: Vec<f64> = robot
        .joints
        .iter()
        .map(|j| j.lower.max(-2.0 * std::f64::consts::PI))
        .collect();
    let upper: Vec<f64> = robot
        .joints
        .iter()
        .map(|j| j.upper.min(2.0 * std::f64::consts::PI))
        .collect();
    let mut q = vec![0.0; robot.dof()];
    for _ in 0..samples {
        ps_kinematics::sampling::random_joints(&mut rng, &lower, &upper, &mut q);
        chain.body_poses(&q, &mut data.body_in_base)?;
        model.pose_side_branches(&q, &mut data)?;
        for (k, &(i, j)) in model.pairs.iter().enumerate() {
            if model.pair_in_contact(&data, i, j) {
                counts[k] += 1;
            }
        }
    }
    let mut out: Vec<DisabledPair> = model.disabled.clone();
    for (k, &(i, j)) in model.pairs.iter().enumerate() {
        let reason = if counts[k] == 0 {
            "never"
        } else if counts[k] == samples {
            "always"
        } else {
            continue;
        };
        out.push(DisabledPair {
            a: model.bodies[i].name.clone(),
            b: model.bodies[j].name.clone(),
            reason: reason.into(),
        });
    }
    Ok(out)
}

/// The text of an allowed-collision file.
pub fn allowed_pairs_toml(pairs: &[DisabledPair], urdf: &Path, samples: u64, clearance: f64) -> String {
    let mut s = format!(
        "# Pairs of robot links that are never checked for self-collision.\n\
         # GENERATED by `placement-scan collision-pairs {}` from {samples} random configurations\n\
         # within joint limits (clearance {clearance} m): adjacent links, pairs never in contact, pairs\n\
         # always in contact. The tool is always checked against every link but the flange.\n\
         samples = {samples}\nclearance_m = {clearance}\n",
        urdf.display()
    );
    for p in pairs {
        s += &format!(
            "\n[[disabled]]\na = \"{}\"\nb = \"{}\"\nreason = \"{}\"\n",
            p.a, p.b, p.reason
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bundled() -> (Robot, PathBuf) {
        let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf");
        let robot = ps_model::load_urdf(&urdf, &ps_model::UrdfOptions::default()).unwrap();
        (robot, urdf)
    }

    #[test]
    fn a_file_sampled_at_another_clearance_is_a_typed_mismatch() {
        let (robot, urdf) = bundled();
        let path = allowed_pairs_path(&urdf);
        assert!(load_allowed_pairs(&path, &robot, 0.005).is_ok());
        match load_allowed_pairs(&path, &robot, 0.010) {
            Err(CollisionError::ClearanceMismatch { file_m, wanted_m, .. }) => {
                assert_eq!((file_m, wanted_m), (0.005, 0.010));
            }
            other => panic!("expected a mismatch, got {other:?}"),
        }
    }

    #[test]
    fn the_written_file_reads_back_at_its_clearance_only() {
        let (robot, urdf) = bundled();
        let pairs = sample_allowed_pairs(&robot, 0.002, MIN_ALLOWED_PAIR_SAMPLES).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.collision.toml");
        std::fs::write(
            &path,
            allowed_pairs_toml(&pairs, &urdf, MIN_ALLOWED_PAIR_SAMPLES, 0.002),
        )
        .unwrap();
        assert_eq!(load_allowed_pairs(&path, &robot, 0.002).unwrap(), pairs);
        assert!(matches!(
            load_allowed_pairs(&path, &robot, 0.005),
            Err(CollisionError::ClearanceMismatch { .. })
        ));
        // A file without its clearance (or with a NaN one) is refused, not trusted.
        std::fs::write(&path, "samples = 20000\n").unwrap();
        let e = load_allowed_pairs(&path, &robot, 0.005).unwrap_err().to_string();
        assert!(e.contains("clearance_m"), "{e}");
        std::fs::write(&path, "samples = 20000\nclearance_m = nan\n").unwrap();
        let e = load_allowed_pairs(&path, &robot, 0.005).unwrap_err().to_string();
        assert!(e.contains("clearance_m") && e.contains("regenerate"), "{e}");
        std::fs::write(&path, "samples = 0\nclearance_m = 0.005\n").unwrap();
        let e = load_allowed_pairs(&path, &robot, 0.005).unwrap_err().to_string();
        assert!(e.contains("samples"), "{e}");
    }

    #[test]
    fn sampling_refuses_too_few_samples_and_bad_clearances() {
        let (robot, _) = bundled();
        // Before: 0 samples disabled every pair ("never in contact").
        for samples in [0, MIN_ALLOWED_PAIR_SAMPLES - 1, MAX_ALLOWED_PAIR_SAMPLES + 1] {
            assert!(matches!(
                sample_allowed_pairs(&robot, 0.005, samples),
                Err(CollisionError::Settings(_))
            ));
        }
        for clearance in [f64::NAN, -0.001, f64::INFINITY, 2.0 * MAX_CLEARANCE_M] {
            assert!(matches!(
                sample_allowed_pairs(&robot, clearance, 20_000),
                Err(CollisionError::Settings(_))
            ));
        }
    }
}

#[cfg(test)]
mod slice_tests {
    use super::*;

    #[test]
    fn a_joint_vector_of_the_wrong_length_is_an_error_not_a_panic() {
        let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/irb1600/irb1600_10_12.urdf");
        let robot = ps_model::load_urdf(&urdf, &ps_model::UrdfOptions::default()).unwrap();
        let model = CollisionModel::new(&robot, None, &Cell::floor_only(), &[], 0.005).unwrap();
        let chain = ps_kinematics::Chain::new(&robot);
        let mut data = model.new_data();
        assert!(matches!(
            model.check(&chain, &[0.0; 3], &mut data),
            Err(KinematicsError::WrongLength { .. })
        ));
        assert!(model.check_detailed_only(&chain, &[0.0; 7], &mut data).is_err());
        assert!(model.check(&chain, &[0.0; 6], &mut data).is_ok());
    }
}
