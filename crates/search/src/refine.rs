//! `refine`: the exhaustive scan's answer at `--grid` with a fraction of its simulations.
//!
//! The fine grid is the scan's own ([`ps_scan::grid::Grid`] at `--grid` in the same box: points
//! at whole multiples of the step), so every point evaluated here is a point the scan evaluates,
//! with the same result. The box is cut into coarse cells of `2^levels` fine steps (the last cell
//! along an axis is shorter when the count does not divide); the cells' corners are evaluated,
//! then every cell whose *lower bound* could still beat the best energy found (the incumbent) is
//! halved along each axis, its new corners evaluated, and so on down to cells of one step, whose
//! points are all corners: every grid point of a cell that was never pruned is evaluated.
//!
//! The lower bound of a cell comes from a local model of the energy: the quadratic of least
//! squares (`QuadraticFit`, 10 coefficients) through the feasible points evaluated on the
//! cell's own lattice (spacing the cell's width) from 2 widths before the cell to 2 after
//! (6 x 6 x 6 lattice points; 3 or 4 widths when fewer than [`MIN_FIT_POINTS`] of those are
//! feasible). The bound is the model's least value over the cell's grid points (or the least
//! feasible corner, if lower) less [`DEFAULT_SAFETY_FACTOR`] times the model's largest residual
//! at the points it was fitted to; a cell is kept while its bound is below the incumbent less
//! [`DEFAULT_RELATIVE_TOLERANCE`] (0.1 %). The model extrapolates the energy's trend across a
//! feasibility boundary from the feasible side, which is where the bundled robot's best sits
//! (a joint limit). A cell refined with a model first drops the halves (at the last halving:
//! the grid points) whose own model bound cannot win, before evaluating them. A cell without a
//! model (own or an ancestor's) is always halved; a cell without a feasible corner is pruned
//! when every corner is out of reach (capsule or quick check), and kept while the model's (else
//! the parent's) bound could win when a corner was rejected during the motion (joint limits,
//! collision).
//!
//! This is a measured bound, not a proof: the residual at the fitted points says how well a
//! quadratic describes the energy around the cell, not how far it can be off between them.
//! Checked against the exhaustive 20 mm scan with `refine_replay` (every region refine pruned,
//! against the least energy the scan found in it): 99.9 % of the model-bounded regions needed a
//! factor of at most 1.19, 5 of 6,519 more than 1.5 (the worst 2.27), and the least energy in
//! any region whose bound was wrong is 5.5 % above the best. What it can miss: a minimum in a
//! region where the energy departs from the local quadratic by more than 1.5 times the fit's
//! worst residual, and a feasible pocket smaller than a cell whose corners are all out of reach.
//! See README ("Search").
//!
//! The yaw and the speed are fixed for `refine` (one `--yaw`, one `--speed`); the lattice is over
//! the work-object origin only. [`RefineSearch`] runs this lattice, then the local stage
//! ([`crate::local`]) from its best points.

use crate::error::SearchError;
use crate::local::{LocalReport, LocalSearch};
use crate::optimizer::{Optimizer, Outcome};
use crate::space::{Point, SearchSpace};
use ps_scan::grid::Grid;
use serde::Serialize;
use std::collections::{BTreeSet, HashMap};

/// Coarse cells are at most this wide (m): `2^levels` fine steps, the most that fits (160 mm at
/// 20 mm, 120 mm at 60 mm). Few enough corners to start cheaply, fine enough that the reach
/// boundary and the collision regions of the bundled robot are seen.
pub const DEFAULT_COARSE_SPACING_M: f64 = 0.16;
/// A model's largest residual is multiplied by this in a cell's bound: on the 20 mm case, 99.9 %
/// of the model-bounded pruned regions needed at most 1.19, 5 of 6,519 more than 1.5 (the worst
/// 2.27), none of them near the best (`refine_replay`; module doc). 2 would cost 1.7x the full
/// simulations (7.9x fewer than the scan instead of 13.7x) for those 5 regions.
pub const DEFAULT_SAFETY_FACTOR: f64 = 1.5;
/// A cell is pruned when its lower bound cannot beat the incumbent by more than this fraction
/// of the incumbent's energy: the acceptance (the exhaustive best, or one within 0.1 %).
pub const DEFAULT_RELATIVE_TOLERANCE: f64 = 1e-3;
/// Most halvings from the coarse cells (a cell of 2^16 steps is far beyond any sensible grid).
const MAX_COARSE_LEVELS: u32 = 16;

/// The settings of [`GridRefine`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RefineSettings {
    /// The finest spacing (m): the exhaustive scan's `--grid`.
    pub grid_step_m: f64,
    /// Coarse cells are `2^coarse_levels` fine steps wide.
    pub coarse_levels: u32,
    /// Multiplies the local model's largest residual in a cell's lower bound.
    pub safety_factor: f64,
    /// Prune a cell unless its lower bound is below `incumbent * (1 - relative_tolerance)`.
    pub relative_tolerance: f64,
}

impl RefineSettings {
    /// Coarse cells of at most [`DEFAULT_COARSE_SPACING_M`].
    pub fn new(grid_step_m: f64) -> RefineSettings {
        let ratio = DEFAULT_COARSE_SPACING_M / grid_step_m;
        let coarse_levels = if ratio.is_finite() && ratio >= 1.0 {
            (ratio.log2().floor() as u32).min(MAX_COARSE_LEVELS)
        } else {
            0
        };
        RefineSettings {
            grid_step_m,
            coarse_levels,
            safety_factor: DEFAULT_SAFETY_FACTOR,
            relative_tolerance: DEFAULT_RELATIVE_TOLERANCE,
        }
    }
}

/// One level of the refinement: cells looked at and what became of them.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LevelReport {
    /// Widest cell edge of the level, in fine steps.
    pub cell_steps: usize,
    /// Cells whose corners were evaluated at this level.
    pub cells: usize,
    /// Cells halved (their lower bound could beat the incumbent, or no model bounds them).
    pub refined: usize,
    /// Cells pruned by the lower bound.
    pub pruned_by_bound: usize,
    /// Cells pruned because no corner is feasible.
    pub pruned_infeasible: usize,
    /// Cells with feasible and infeasible corners (at a feasibility boundary).
    pub boundary: usize,
    /// New grid points evaluated for this level's cells.
    pub points: usize,
    /// Of which fully simulated (past the quick check).
    pub full_simulations: usize,
    /// Cells bounded by the local quadratic model (the others by the slope or curvature rule).
    pub fitted: usize,
    /// Cells halved because a model's bound (own or inherited) could beat the incumbent.
    pub refined_by_model: usize,
}

/// A region refine did not evaluate, and why: the grid points of `lo..=hi` (fine indices per
/// axis, x y z) were not all evaluated because their lower bound `bound_j` could not beat the
/// incumbent less the tolerance. Kept so that a rule can be checked against an exhaustive scan
/// (`cargo run --release -p ps-search --example refine_replay`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PrunedRegion {
    pub lo: [usize; 3],
    pub hi: [usize; 3],
    /// The lower bound (J) that pruned it.
    pub bound_j: f64,
    /// The bound's margin (J): the safety factor times the model's largest residual, for a
    /// region bounded by a model; `None` for the slope, curvature or infeasibility rules.
    pub model_margin_j: Option<f64>,
}

/// What the lattice stage did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct GridReport {
    pub settings: Option<RefineSettings>,
    /// Points of the exhaustive grid in the box.
    pub grid_points: u64,
    /// Of which evaluated.
    pub evaluated_points: usize,
    pub levels: Vec<LevelReport>,
}

/// A box of the fine grid: inclusive fine-index ranges per axis.
#[derive(Clone, Copy, Debug)]
struct Cell {
    lo: [usize; 3],
    hi: [usize; 3],
    /// The parent's bound (J): what a cell without a feasible corner or model of its own could
    /// hold at best; `-inf` at the coarse level.
    inherited_bound_j: f64,
    /// The energy model of the nearest ancestor that had one (see [`GridRefine::fit_around`]):
    /// the bound of a cell without a model of its own.
    model: Option<QuadraticFit>,
}

impl Cell {
    fn corners(&self) -> Vec<[usize; 3]> {
        let mut v = Vec::with_capacity(8);
        for &z in &dedup2(self.lo[2], self.hi[2]) {
            for &y in &dedup2(self.lo[1], self.hi[1]) {
                for &x in &dedup2(self.lo[0], self.hi[0]) {
                    v.push([x, y, z]);
                }
            }
        }
        v
    }

    /// Every point of a cell one step wide (or less) along each axis is a corner.
    fn is_finest(&self) -> bool {
        (0..3).all(|a| self.hi[a] - self.lo[a] <= 1)
    }

    /// The grid points of the cell, x fastest.
    fn points(&self) -> impl Iterator<Item = [usize; 3]> + '_ {
        (self.lo[2]..=self.hi[2]).flat_map(move |z| {
            (self.lo[1]..=self.hi[1]).flat_map(move |y| (self.lo[0]..=self.hi[0]).map(move |x| [x, y, z]))
        })
    }

    fn halves(&self, bound_j: f64, model: Option<QuadraticFit>) -> Vec<Cell> {
        let split = |a: usize| -> Vec<(usize, usize)> {
            let (lo, hi) = (self.lo[a], self.hi[a]);
            if hi - lo >= 2 {
                let mid = lo + (hi - lo) / 2;
                vec![(lo, mid), (mid, hi)]
            } else {
                vec![(lo, hi)]
            }
        };
        let (xs, ys, zs) = (split(0), split(1), split(2));
        let mut v = Vec::with_capacity(8);
        for &(zl, zh) in &zs {
            for &(yl, yh) in &ys {
                for &(xl, xh) in &xs {
                    v.push(Cell {
                        lo: [xl, yl, zl],
                        hi: [xh, yh, zh],
                        inherited_bound_j: bound_j,
                        model,
                    });
                }
            }
        }
        v
    }
}

fn dedup2(a: usize, b: usize) -> Vec<usize> {
    if a == b {
        vec![a]
    } else {
        vec![a, b]
    }
}

/// The lattice stage of `refine` (see the module doc) as an [`Optimizer`]: asks the corners of one
/// level's cells, then decides the cells once every corner is told.
pub struct GridRefine {
    space: SearchSpace,
    grid: Grid,
    settings: RefineSettings,
    /// Energy (J) of every evaluated grid point by fine index; `None`: infeasible.
    values: HashMap<[usize; 3], Option<f64>>,
    /// Infeasible grid points rejected after the quick check (during the motion: collision,
    /// limits), as opposed to out of reach.
    rejected_in_motion: std::collections::HashSet<[usize; 3]>,
    /// Cells of the current level (their corners are asked).
    cells: Vec<Cell>,
    pending: Vec<[usize; 3]>,
    next: usize,
    asked: Vec<[usize; 3]>,
    report: GridReport,
    pruned: Vec<PrunedRegion>,
    done: bool,
}

impl GridRefine {
    /// The lattice over `space`'s box; the yaw and speed must be fixed.
    pub fn new(space: SearchSpace, settings: RefineSettings) -> Result<GridRefine, SearchError> {
        if space.yaw_rad[0] != space.yaw_rad[1] {
            return Err(SearchError::settings(
                "--yaw",
                "refine searches one yaw (its lattice is over the work-object origin)",
                "give one --yaw, or use --method bo, sa or random for a yaw range",
            ));
        }
        if space.speed_m_s.is_some_and(|[lo, hi]| lo != hi) {
            return Err(SearchError::settings(
                "--speed",
                "refine searches one programmed speed",
                "give one --speed, or use --method bo, sa or random for a speed range",
            ));
        }
        if !(settings.relative_tolerance.is_finite() && (0.0..0.5).contains(&settings.relative_tolerance)) {
            return Err(SearchError::settings(
                "relative tolerance",
                format!("{} is not in [0, 0.5)", settings.relative_tolerance),
                "give e.g. 0.001 (0.1 %)",
            ));
        }
        if !(settings.safety_factor.is_finite() && settings.safety_factor >= 1.0) {
            return Err(SearchError::settings(
                "safety factor",
                format!("{} is below 1 or not finite", settings.safety_factor),
                "give 1 or more",
            ));
        }
        if settings.coarse_levels > MAX_COARSE_LEVELS {
            return Err(SearchError::settings(
                "coarse levels",
                format!("{} halvings", settings.coarse_levels),
                format!("give at most {MAX_COARSE_LEVELS}"),
            ));
        }
        let grid = Grid::new(space.min_m.into(), space.max_m.into(), settings.grid_step_m)
            .map_err(|e| SearchError::settings("--grid / --bounds", e, "give a positive --grid inside --bounds"))?;
        let coarse = 1usize << settings.coarse_levels;
        let breaks = |n: usize| -> Vec<usize> {
            let mut b: Vec<usize> = (0..n).step_by(coarse).collect();
            if *b.last().unwrap_or(&0) != n - 1 {
                b.push(n - 1);
            }
            b
        };
        let [bx, by, bz] = [0, 1, 2].map(|a| breaks(grid.counts[a]));
        let spans = |b: &[usize]| -> Vec<(usize, usize)> {
            if b.len() == 1 {
                vec![(b[0], b[0])]
            } else {
                b.windows(2).map(|w| (w[0], w[1])).collect()
            }
        };
        let mut cells = Vec::new();
        for &(zl, zh) in &spans(&bz) {
            for &(yl, yh) in &spans(&by) {
                for &(xl, xh) in &spans(&bx) {
                    cells.push(Cell {
                        lo: [xl, yl, zl],
                        hi: [xh, yh, zh],
                        inherited_bound_j: f64::NEG_INFINITY,
                        model: None,
                    });
                }
            }
        }
        let mut refine = GridRefine {
            space,
            report: GridReport {
                settings: Some(settings),
                grid_points: grid.len(),
                ..GridReport::default()
            },
            grid,
            settings,
            values: HashMap::new(),
            rejected_in_motion: Default::default(),
            cells: Vec::new(),
            pending: Vec::new(),
            next: 0,
            asked: Vec::new(),
            pruned: Vec::new(),
            done: false,
        };
        refine.start_level(cells);
        Ok(refine)
    }

    /// The fine grid (the exhaustive scan's).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    pub fn report(&self) -> &GridReport {
        &self.report
    }

    /// The regions pruned so far, in the order decided.
    pub fn pruned(&self) -> &[PrunedRegion] {
        &self.pruned
    }

    /// Evaluated grid points by energy (feasible only), lowest first, ties by fine index.
    pub fn ranked(&self) -> Vec<(Point, f64)> {
        let mut v: Vec<([usize; 3], f64)> = self.values.iter().filter_map(|(i, e)| e.map(|e| (*i, e))).collect();
        v.sort_by(|a, b| {
            a.1.total_cmp(&b.1)
                .then([a.0[2], a.0[1], a.0[0]].cmp(&[b.0[2], b.0[1], b.0[0]]))
        });
        v.into_iter().map(|(i, e)| (self.point(i), e)).collect()
    }

    fn point(&self, i: [usize; 3]) -> Point {
        let [nx, ny, _] = self.grid.counts;
        let p = self.grid.point((i[0] + nx * (i[1] + ny * i[2])) as u64);
        Point {
            position_m: [p.x, p.y, p.z],
            yaw_rad: self.space.yaw_rad[0],
            speed_m_s: self.space.speed_m_s.map(|[lo, _]| lo),
        }
    }

    fn incumbent(&self) -> f64 {
        self.values.values().flatten().fold(f64::INFINITY, |a, &b| a.min(b))
    }

    /// Queues the corners of `cells` that are not evaluated yet (in z, y, x order).
    fn start_level(&mut self, cells: Vec<Cell>) {
        let new: BTreeSet<[usize; 3]> = cells
            .iter()
            .flat_map(Cell::corners)
            .filter(|c| !self.values.contains_key(c))
            .map(|c| [c[2], c[1], c[0]])
            .collect();
        self.pending = new.into_iter().map(|c| [c[2], c[1], c[0]]).collect();
        self.next = 0;
        self.report.levels.push(LevelReport {
            cell_steps: cells
                .iter()
                .map(|c| (0..3).map(|a| c.hi[a] - c.lo[a]).max().unwrap_or(0))
                .max()
                .unwrap_or(0),
            cells: cells.len(),
            points: self.pending.len(),
            ..LevelReport::default()
        });
        self.cells = cells;
    }

    /// The quadratic of least squares through the feasible points evaluated on the cell's own
    /// lattice (spacing the cell's width along each axis) from one width before the cell to one
    /// after (4 x 4 x 4 lattice points, the cell's corners included); `None` when fewer than
    /// [`MIN_FIT_POINTS`] are feasible, the cell is flat along an axis, or the points do not
    /// determine a quadratic.
    fn fit_around(&self, cell: &Cell) -> Option<QuadraticFit> {
        (FIT_REACH_WIDTHS..=FIT_REACH_MAX_WIDTHS).find_map(|reach| self.fit_reaching(cell, reach))
    }

    /// [`GridRefine::fit_around`] over the lattice reaching `reach` widths beyond the cell.
    fn fit_reaching(&self, cell: &Cell, reach: usize) -> Option<QuadraticFit> {
        let width: [usize; 3] = [0, 1, 2].map(|a| cell.hi[a] - cell.lo[a]);
        if width.contains(&0) {
            return None;
        }
        let counts = self.grid.counts;
        let along = |a: usize| -> Vec<usize> {
            (0..=reach)
                .rev()
                .map(|k| cell.lo[a].checked_sub(k * width[a]))
                .chain((0..=reach).map(|k| Some(cell.hi[a] + k * width[a])))
                .flatten()
                .filter(|&i| i < counts[a])
                .collect()
        };
        let (xs, ys, zs) = (along(0), along(1), along(2));
        let centre = [0, 1, 2].map(|a| (cell.lo[a] + cell.hi[a]) as f64 / 2.0);
        let mut points = Vec::with_capacity(64);
        for &z in &zs {
            for &y in &ys {
                for &x in &xs {
                    if let Some(e) = self.values.get(&[x, y, z]).copied().flatten() {
                        points.push(([x, y, z], e));
                    }
                }
            }
        }
        QuadraticFit::new(&points, centre, width)
    }

    /// Decides every cell of the level (prune or halve) and starts the next level.
    fn decide_level(&mut self) {
        let incumbent = self.incumbent();
        let target_j = incumbent - self.settings.relative_tolerance * incumbent.abs();
        let mut level = self.report.levels.pop().unwrap_or_default();
        let cells: Vec<Cell> = std::mem::take(&mut self.cells)
            .into_iter()
            .filter(|c| !c.is_finest())
            .collect();
        let mut children = Vec::new();
        for cell in &cells {
            let corners = cell.corners();
            let lowest = corners
                .iter()
                .filter_map(|c| self.values.get(c).copied().flatten())
                .reduce(f64::min);
            let rejected_in_motion = corners.iter().any(|c| self.rejected_in_motion.contains(c));
            if lowest.is_some() && corners.iter().any(|c| self.values.get(c).copied().flatten().is_none()) {
                level.boundary += 1;
            }
            // The local quadratic model of the energy (its own, else its nearest ancestor's):
            // the cell's bound is the model's least value over its grid points (or the least
            // feasible corner, if lower) less the safety factor times the model's largest
            // residual; see `fit_around`.
            let own = self.fit_around(cell);
            level.fitted += usize::from(own.is_some());
            let model = own.or(cell.model);
            let margin_j = model.map_or(0.0, |fit| self.settings.safety_factor * fit.max_residual_j);
            let model_bound_j = model.map(|fit| fit.least_in(cell) - margin_j);
            let Some(lowest) = lowest else {
                // Out of reach at every corner: pruned. Rejected during the motion (joint
                // limits, collision: a region the best may sit next to): looked into while the
                // model's (else the parent's) bound could beat the incumbent.
                let bound_j = model_bound_j.unwrap_or(cell.inherited_bound_j);
                if rejected_in_motion && bound_j < target_j {
                    level.refined += 1;
                    level.boundary += 1;
                    children.extend(cell.halves(bound_j, model));
                } else {
                    level.pruned_infeasible += 1;
                    self.pruned.push(PrunedRegion {
                        lo: cell.lo,
                        hi: cell.hi,
                        bound_j: if rejected_in_motion { bound_j } else { f64::INFINITY },
                        model_margin_j: model.filter(|_| rejected_in_motion).map(|_| margin_j),
                    });
                }
                continue;
            };
            let (Some(model_j), Some(fit)) = (model_bound_j, model) else {
                // No model here nor in an ancestor (too few feasible points around): nothing
                // bounds the cell, so it is halved.
                level.refined += 1;
                children.extend(cell.halves(f64::NEG_INFINITY, None));
                continue;
            };
            let bound_j = lowest.min(model_j);
            if bound_j >= target_j {
                level.pruned_by_bound += 1;
                self.pruned.push(PrunedRegion {
                    lo: cell.lo,
                    hi: cell.hi,
                    bound_j,
                    model_margin_j: Some(margin_j),
                });
                continue;
            }
            level.refined += 1;
            level.refined_by_model += 1;
            // The halves (or, at the last halving, the grid points) the model already puts out
            // of reach of the target are pruned before they are evaluated.
            let parts: Vec<Cell> = if (0..3).all(|a| cell.hi[a] - cell.lo[a] <= 2) {
                cell.points()
                    .filter(|i| !self.values.contains_key(i))
                    .map(|i| Cell {
                        lo: i,
                        hi: i,
                        inherited_bound_j: bound_j,
                        model,
                    })
                    .collect()
            } else {
                cell.halves(bound_j, model)
            };
            for part in parts {
                let part_bound_j = fit.least_in(&part) - margin_j;
                if part_bound_j < target_j {
                    children.push(part);
                } else {
                    self.pruned.push(PrunedRegion {
                        lo: part.lo,
                        hi: part.hi,
                        bound_j: part_bound_j,
                        model_margin_j: Some(margin_j),
                    });
                }
            }
        }
        self.report.levels.push(level);
        if children.is_empty() {
            self.done = true;
        } else {
            self.start_level(children);
        }
    }
}

impl Optimizer for GridRefine {
    fn name(&self) -> &'static str {
        "refine"
    }

    fn ask(&mut self, max: usize) -> Vec<Point> {
        while !self.done && self.next >= self.pending.len() {
            self.decide_level();
        }
        if self.done {
            return Vec::new();
        }
        let end = (self.next + max.max(1)).min(self.pending.len());
        self.asked = self.pending[self.next..end].to_vec();
        self.next = end;
        self.asked.iter().map(|&i| self.point(i)).collect()
    }

    fn tell(&mut self, told: &[(Point, Outcome)]) {
        for (i, (_, outcome)) in self.asked.iter().zip(told) {
            self.values.insert(*i, outcome.energy_j());
            let past_quick_check = match outcome {
                Outcome::Feasible { .. } => true,
                Outcome::Infeasible { stage, .. } => !matches!(stage.as_str(), "capsule" | "quick"),
            };
            if past_quick_check {
                if let Some(level) = self.report.levels.last_mut() {
                    level.full_simulations += 1;
                }
            }
            if !outcome.is_feasible() && past_quick_check {
                self.rejected_in_motion.insert(*i);
            }
        }
        self.report.evaluated_points = self.values.len();
        self.asked.clear();
    }
}

/// Fewest feasible lattice points for a local quadratic model (10 coefficients): enough that
/// the largest residual says something about how well a quadratic describes the energy there.
pub const MIN_FIT_POINTS: usize = 16;
/// The lattice of a cell's model reaches this many cell widths beyond the cell on each side.
const FIT_REACH_WIDTHS: usize = 2;
const FIT_REACH_MAX_WIDTHS: usize = 4;
/// A fit whose smallest singular value is below this fraction of its largest is not trusted
/// (the points nearly lie on a surface that does not determine a quadratic).
const FIT_CONDITION_MIN: f64 = 1e-6;

/// The least error (a fraction of the energy) a model is taken to have: its residuals at its own
/// points vanish where the energy is almost a quadratic there, its error between them need not
/// (5 mJ at 500 J; the simulator's timing grid moves the energy by more).
const MODEL_ERROR_FLOOR: f64 = 1e-5;

/// `1, u, v, w, u^2, v^2, w^2, uv, uw, vw`.
fn quadratic_terms(u: [f64; 3]) -> [f64; 10] {
    [
        1.0,
        u[0],
        u[1],
        u[2],
        u[0] * u[0],
        u[1] * u[1],
        u[2] * u[2],
        u[0] * u[1],
        u[0] * u[2],
        u[1] * u[2],
    ]
}

/// A quadratic energy model (J) in the coordinates of one cell: `u_a = (i_a - centre_a) /
/// width_a` (fine indices).
#[derive(Clone, Copy, Debug)]
struct QuadraticFit {
    coefficients: [f64; 10],
    centre: [f64; 3],
    width: [usize; 3],
    /// Largest |model - energy| over the fitted points (J).
    max_residual_j: f64,
}

impl QuadraticFit {
    fn new(points: &[([usize; 3], f64)], centre: [f64; 3], width: [usize; 3]) -> Option<QuadraticFit> {
        if points.len() < MIN_FIT_POINTS {
            return None;
        }
        let unit = |i: [usize; 3]| [0, 1, 2].map(|a| (i[a] as f64 - centre[a]) / width[a] as f64);
        let a = nalgebra::DMatrix::from_fn(points.len(), 10, |r, c| quadratic_terms(unit(points[r].0))[c]);
        let b = nalgebra::DVector::from_iterator(points.len(), points.iter().map(|p| p.1));
        let svd = a.clone().svd(true, true);
        let largest = svd.singular_values.max();
        // `is_gt` is false for NaN too: a fit of non-finite energies is not trusted either.
        let well_conditioned = svd
            .singular_values
            .min()
            .partial_cmp(&(FIT_CONDITION_MIN * largest))
            .is_some_and(|o| o.is_gt());
        if !well_conditioned {
            return None;
        }
        let x = svd.solve(&b, 0.0).ok()?;
        let floor_j = MODEL_ERROR_FLOOR * b.amax();
        let max_residual_j = (a * &x - b).amax().max(floor_j);
        let mut coefficients = [0.0; 10];
        coefficients.copy_from_slice(x.as_slice());
        max_residual_j.is_finite().then_some(QuadraticFit {
            coefficients,
            centre,
            width,
            max_residual_j,
        })
    }

    fn at(&self, i: [usize; 3]) -> f64 {
        let u = [0, 1, 2].map(|a| (i[a] as f64 - self.centre[a]) / self.width[a] as f64);
        quadratic_terms(u)
            .iter()
            .zip(&self.coefficients)
            .map(|(t, c)| t * c)
            .sum()
    }

    /// The model's least value over the grid points of `cell` (J).
    fn least_in(&self, cell: &Cell) -> f64 {
        cell.points().map(|i| self.at(i)).fold(f64::INFINITY, f64::min)
    }
}

/// Grid points the local stage starts from (the best ones, see [`crate::local`]).
pub const LOCAL_STARTS: usize = 3;

/// What `refine` did: the lattice stage and the local stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RefineReport {
    pub grid: GridReport,
    /// Evaluations of the lattice stage (the first ones of the history).
    pub grid_evaluations: usize,
    /// Best energy (J) on the grid.
    pub grid_best_j: Option<f64>,
    /// The local stage; `None` with `--local 0`.
    pub local: Option<LocalReport>,
}

/// `--method refine`: [`GridRefine`], then [`LocalSearch`] from its [`LOCAL_STARTS`] best points
/// with `local_budget` evaluations (0: none).
pub struct RefineSearch {
    grid: GridRefine,
    local: Option<LocalSearch>,
    local_budget: usize,
    grid_evaluations: usize,
    space: SearchSpace,
}

impl RefineSearch {
    pub fn new(space: SearchSpace, settings: RefineSettings, local_budget: usize) -> Result<RefineSearch, SearchError> {
        Ok(RefineSearch {
            grid: GridRefine::new(space, settings)?,
            local: None,
            local_budget,
            grid_evaluations: 0,
            space,
        })
    }

    pub fn grid(&self) -> &GridRefine {
        &self.grid
    }

    /// The report of both stages.
    pub fn report(&self) -> RefineReport {
        RefineReport {
            grid: self.grid.report().clone(),
            grid_evaluations: self.grid_evaluations,
            grid_best_j: self.grid.ranked().first().map(|b| b.1),
            local: self.local.as_ref().map(|l| l.report()),
        }
    }
}

impl Optimizer for RefineSearch {
    fn name(&self) -> &'static str {
        "refine"
    }

    fn ask(&mut self, max: usize) -> Vec<Point> {
        if self.local.is_none() {
            let points = self.grid.ask(max);
            if !points.is_empty() {
                return points;
            }
            if self.local_budget == 0 {
                return Vec::new();
            }
            let grid_step_m = self.grid.grid().step;
            let starts: Vec<(Point, f64)> = self.grid.ranked().into_iter().take(LOCAL_STARTS).collect();
            self.local = Some(LocalSearch::new(self.space, &starts, grid_step_m, self.local_budget));
        }
        self.local.as_mut().map_or_else(Vec::new, |l| l.ask(max))
    }

    fn tell(&mut self, told: &[(Point, Outcome)]) {
        match &mut self.local {
            None => {
                self.grid_evaluations += told.len();
                self.grid.tell(told);
            }
            Some(l) => l.tell(told),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space() -> SearchSpace {
        SearchSpace::new([-0.1, 0.0, 0.0], [0.5, 0.3, 0.2], [0.0, 0.0], None).unwrap()
    }

    /// Drives the lattice to its end with `outcome` of each asked position, `max` at a time.
    fn drive_outcomes(g: &mut GridRefine, max: usize, outcome: &dyn Fn([f64; 3]) -> Outcome) -> Vec<Point> {
        let mut all = Vec::new();
        loop {
            let pts = g.ask(max);
            if pts.is_empty() {
                return all;
            }
            let told: Vec<(Point, Outcome)> = pts.iter().map(|p| (*p, outcome(p.position_m))).collect();
            g.tell(&told);
            all.extend(pts);
        }
    }

    fn feasible(energy_j: f64) -> Outcome {
        Outcome::Feasible {
            energy_j,
            cycle_time_s: Some(1.0),
        }
    }

    fn infeasible(stage: &str, code: &str) -> Outcome {
        Outcome::Infeasible {
            stage: stage.into(),
            code: code.into(),
            detail: String::new(),
        }
    }

    /// Drives the lattice with an analytic energy (`None` where infeasible).
    fn drive(g: &mut GridRefine, max: usize, f: &dyn Fn([f64; 3]) -> Option<f64>) -> Vec<Point> {
        drive_outcomes(g, max, &|p| {
            f(p).map_or_else(|| infeasible("quick", "unreachable"), feasible)
        })
    }

    fn bowl(p: [f64; 3]) -> Option<f64> {
        let c = [0.23, 0.11, 0.07];
        (p[0] < 0.45).then(|| 100.0 + 500.0 * (0..3).map(|i| (p[i] - c[i]).powi(2)).sum::<f64>())
    }

    #[test]
    fn finds_the_grid_minimum_of_a_bowl_with_fewer_points_and_any_batch_size() {
        let settings = RefineSettings::new(0.01);
        let mut g = GridRefine::new(space(), settings).unwrap();
        let asked = drive(&mut g, 64, &bowl);
        // The exhaustive answer on the same grid.
        let grid = *g.grid();
        let exhaustive = (0..grid.len())
            .filter_map(|i| {
                let p = grid.point(i);
                bowl([p.x, p.y, p.z])
            })
            .fold(f64::INFINITY, f64::min);
        assert_eq!(g.ranked()[0].1, exhaustive);
        assert!(
            (asked.len() as u64) * 5 < grid.len(),
            "{} of {}",
            asked.len(),
            grid.len()
        );
        // Every asked point is a point of the grid, once.
        let mut seen = std::collections::HashSet::new();
        for p in &asked {
            assert!(seen.insert(p.position_m.map(f64::to_bits)));
        }
        let mut one = GridRefine::new(space(), settings).unwrap();
        assert_eq!(drive(&mut one, 1, &bowl), asked);
    }

    /// A smooth energy that is not a quadratic (a ripple of 0.5 J on a tilt and a bowl), whose
    /// least feasible value lies on a curved feasibility boundary (`x >= b(y, z)`): the slope
    /// of 40 J/m along x pushes the minimum onto it. Infeasible points within 0.05 m of the
    /// boundary are rejected "in the motion" (stage `full`, as joint limits are), farther ones
    /// by the quick check.
    fn on_boundary(p: [f64; 3]) -> Result<f64, &'static str> {
        let excess = p[0] - (0.05 + 0.8 * (p[1] - 0.12).powi(2) + 0.5 * (p[2] - 0.1).powi(2));
        if excess < -0.05 {
            return Err("quick");
        }
        if excess < 0.0 {
            return Err("full");
        }
        Ok(100.0
            + 40.0 * p[0]
            + 60.0 * ((p[1] - 0.12).powi(2) + (p[2] - 0.08).powi(2))
            + 0.5 * (9.0 * p[0]).sin() * (7.0 * p[1]).cos())
    }

    /// [`drive`] with the stage of each infeasible position (`Err(stage)`).
    fn drive_staged(g: &mut GridRefine, max: usize, f: &dyn Fn([f64; 3]) -> Result<f64, &'static str>) -> Vec<Point> {
        drive_outcomes(g, max, &|p| {
            f(p).map_or_else(|stage| infeasible(stage, "limit"), feasible)
        })
    }

    #[test]
    fn finds_a_minimum_on_the_feasibility_boundary_and_every_pruned_bound_holds() {
        let settings = RefineSettings::new(0.01);
        let mut g = GridRefine::new(space(), settings).unwrap();
        let asked = drive_staged(&mut g, 64, &on_boundary);
        let grid = *g.grid();
        let [nx, ny, _] = grid.counts;
        let at = |i: [usize; 3]| {
            let p = grid.point((i[0] + nx * (i[1] + ny * i[2])) as u64);
            on_boundary([p.x, p.y, p.z]).ok()
        };
        let exhaustive = (0..grid.len())
            .filter_map(|i| {
                let p = grid.point(i);
                on_boundary([p.x, p.y, p.z]).ok()
            })
            .fold(f64::INFINITY, f64::min);
        // The minimum is on the boundary: a grid step further into the feasible side costs more.
        let best = g.ranked()[0].0.position_m;
        assert!(on_boundary([best[0] - 0.01, best[1], best[2]]).is_err(), "{best:?}");
        assert_eq!(g.ranked()[0].1, exhaustive);
        assert!(
            (asked.len() as u64) * 4 < grid.len(),
            "{} of {}",
            asked.len(),
            grid.len()
        );
        // No pruned region holds a feasible point below the bound that pruned it (the model's
        // residual margin covers the ripple), and the model bounded most of them.
        assert!(g.pruned().iter().filter(|r| r.model_margin_j.is_some()).count() * 2 > g.pruned().len());
        for r in g.pruned() {
            for z in r.lo[2]..=r.hi[2] {
                for y in r.lo[1]..=r.hi[1] {
                    for x in r.lo[0]..=r.hi[0] {
                        if let Some(e) = at([x, y, z]) {
                            assert!(e >= r.bound_j, "{r:?} holds {e} J at {:?}", [x, y, z]);
                        }
                    }
                }
            }
        }
        let mut one = GridRefine::new(space(), settings).unwrap();
        assert_eq!(drive_staged(&mut one, 1, &on_boundary), asked);
    }

    #[test]
    fn the_model_of_a_quadratic_is_exact_and_its_least_value_is_on_the_grid() {
        let q = |i: [usize; 3]| {
            let u = i.map(|v| v as f64);
            3.0 + 0.5 * (u[0] - 4.3).powi(2) + 0.25 * (u[1] - 2.0).powi(2) + (u[2] - 5.0).powi(2) + 0.1 * u[0] * u[1]
        };
        let mut points = Vec::new();
        for z in [2, 4, 6, 8] {
            for y in [0, 2, 4, 6] {
                for x in [2, 4, 6, 8] {
                    points.push(([x, y, z], q([x, y, z])));
                }
            }
        }
        let fit = QuadraticFit::new(&points, [5.0, 3.0, 5.0], [2, 2, 2]).unwrap();
        assert!(
            fit.max_residual_j <= MODEL_ERROR_FLOOR * 100.0,
            "{}",
            fit.max_residual_j
        );
        let cell = Cell {
            lo: [4, 2, 4],
            hi: [6, 4, 6],
            inherited_bound_j: f64::NEG_INFINITY,
            model: None,
        };
        let mut least = f64::INFINITY;
        for z in 4..=6 {
            for y in 2..=4 {
                for x in 4..=6 {
                    assert!((fit.at([x, y, z]) - q([x, y, z])).abs() < 1e-9);
                    least = least.min(q([x, y, z]));
                }
            }
        }
        assert!((fit.least_in(&cell) - least).abs() < 1e-9);
        // Too few points, or points on one plane: no model.
        assert!(QuadraticFit::new(&points[..MIN_FIT_POINTS - 1], [5.0, 3.0, 5.0], [2, 2, 2]).is_none());
        let flat: Vec<([usize; 3], f64)> = points.iter().filter(|p| p.0[2] == 4).cloned().collect();
        assert!(QuadraticFit::new(&flat, [5.0, 3.0, 5.0], [2, 2, 2]).is_none());
    }

    #[test]
    fn a_yaw_or_speed_range_is_refused() {
        let s = SearchSpace::new([0.0; 3], [1.0; 3], [0.0, 0.5], None).unwrap();
        let e = GridRefine::new(s, RefineSettings::new(0.1)).err().unwrap();
        assert!(e.to_string().contains("--yaw"), "{e}");
        let s = SearchSpace::new([0.0; 3], [1.0; 3], [0.0, 0.0], Some([0.2, 1.0])).unwrap();
        assert!(GridRefine::new(s, RefineSettings::new(0.1)).is_err());
        assert!(GridRefine::new(space(), RefineSettings::new(0.0)).is_err());
    }
}
