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
//! The lower bound of a cell comes from the energy's measured smoothness, with a safety factor
//! ([`DEFAULT_SAFETY_FACTOR`]) on what was measured, and a cell is kept while its bound is below
//! the incumbent less [`DEFAULT_RELATIVE_TOLERANCE`] (0.1 %):
//! - all corners feasible: the least corner energy less `M sum(w_a^2) / 8`, the interpolation
//!   error of a function whose second derivatives are at most `M`, the largest second difference
//!   measured along the lattice through the cell's corners (or its ancestors');
//! - some corners infeasible (the feasibility boundary): the least feasible corner energy less the
//!   steepest slope between feasible corners times the farthest a point of the cell is from a
//!   feasible corner;
//! - no corner feasible: pruned when every corner is out of reach (capsule or quick check); kept
//!   while the parent's bound could win when a corner was rejected during the motion (joint
//!   limits, collision: the bundled robot's best sits at a joint-limit boundary).
//!
//! A cell that cannot measure its own slope or curvature (fewer than two feasible corners, no
//! second difference) takes the steepest of its level.
//!
//! What it can miss: a feasible pocket smaller than a coarse cell whose corners are all out of
//! reach, and a minimum where the energy inside a cell is steeper (or curves more) than the safety
//! factor times what was measured around it. See README ("Search") for the 20 mm case.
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
/// The measured slope is multiplied by this before bounding a cell: the energy may be steeper
/// inside a cell than between its corners (the corners of a cell across a valley see little slope).
pub const DEFAULT_SAFETY_FACTOR: f64 = 2.0;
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
    /// Multiplies the measured energy slope in a cell's lower bound.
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
    /// Cells halved (their lower bound could beat the incumbent).
    pub refined: usize,
    /// Cells pruned by the lower bound.
    pub pruned_by_bound: usize,
    /// Cells pruned because no corner is feasible.
    pub pruned_infeasible: usize,
    /// Cells with feasible and infeasible corners (bounded by the slope rule).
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

/// What a cell's corners say (see [`GridRefine::measure`]).
struct Measured {
    /// Least energy of a feasible corner (J); `None`: no corner is feasible.
    lowest_j: Option<f64>,
    all_feasible: bool,
    /// Some corner was rejected after the quick check.
    rejected_in_motion: bool,
    /// Steepest slope between two feasible corners (J/m).
    slope_j_m: Option<f64>,
    /// Largest second difference along an axis through a corner at the cell's width (J/m^2).
    curvature_j_m2: Option<f64>,
    /// The farthest a point of the cell is from a feasible corner (m).
    reach_m: f64,
}

/// A box of the fine grid: inclusive fine-index ranges per axis, and the steepest slope (J/m)
/// measured in its ancestors.
#[derive(Clone, Copy, Debug)]
struct Cell {
    lo: [usize; 3],
    hi: [usize; 3],
    inherited_slope_j_m: f64,
    /// The largest second difference (J/m^2) measured in its ancestors.
    inherited_curvature_j_m2: f64,
    /// The parent's least feasible corner energy less its bound's margin (J): what a cell
    /// without a feasible corner of its own could hold at best; `-inf` at the coarse level.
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

    fn halves(&self, slope: f64, curvature: f64, bound_j: f64, model: Option<QuadraticFit>) -> Vec<Cell> {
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
                        inherited_slope_j_m: slope,
                        inherited_curvature_j_m2: curvature,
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
                        inherited_slope_j_m: 0.0,
                        inherited_curvature_j_m2: 0.0,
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

    /// What the evaluated corners of `cell` (and their lattice neighbours) say.
    fn measure(&self, cell: &Cell) -> Measured {
        let step = self.settings.grid_step_m;
        let corners = cell.corners();
        let feasible: Vec<([f64; 3], f64)> = corners
            .iter()
            .filter_map(|c| {
                self.values
                    .get(c)
                    .copied()
                    .flatten()
                    .map(|e| (c.map(|i| i as f64 * step), e))
            })
            .collect();
        let mut slope: Option<f64> = None;
        for (k, (a, ea)) in feasible.iter().enumerate() {
            for (b, eb) in &feasible[k + 1..] {
                let d = ((0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>()).sqrt();
                if d > 0.0 {
                    slope = Some(slope.unwrap_or(0.0).max((ea - eb).abs() / d));
                }
            }
        }
        let mut curvature: Option<f64> = None;
        for c in &corners {
            for a in 0..3 {
                let w = cell.hi[a] - cell.lo[a];
                if w > 0 {
                    if let Some(d2) = self.second_difference(*c, a, w) {
                        let w_m = w as f64 * step;
                        curvature = Some(curvature.unwrap_or(0.0).max(d2.abs() / (w_m * w_m)));
                    }
                }
            }
        }
        // The farthest point of the cell from its nearest feasible corner, looked for among the
        // 27 points of the cell's 3 x 3 x 3 lattice (corners, edge and face midpoints, centre):
        // exact when the feasible corners are all but one, a face or an edge; within a few per
        // cent otherwise (the safety factor covers that).
        let mut reach_m: f64 = 0.0;
        if !feasible.is_empty() {
            for k in 0..27 {
                let t = [k % 3, (k / 3) % 3, k / 9];
                let x: [f64; 3] = [0, 1, 2]
                    .map(|a| (cell.lo[a] as f64 + (cell.hi[a] - cell.lo[a]) as f64 * t[a] as f64 / 2.0) * step);
                let nearest = feasible
                    .iter()
                    .map(|(c, _)| ((0..3).map(|a| (x[a] - c[a]).powi(2)).sum::<f64>()).sqrt())
                    .fold(f64::INFINITY, f64::min);
                reach_m = reach_m.max(nearest);
            }
        }
        Measured {
            reach_m,
            lowest_j: feasible.iter().map(|f| f.1).reduce(f64::min),
            all_feasible: feasible.len() == corners.len(),
            rejected_in_motion: corners.iter().any(|c| self.rejected_in_motion.contains(c)),
            slope_j_m: slope,
            curvature_j_m2: curvature,
        }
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

    /// `E(c - w e_a) - 2 E(c) + E(c + w e_a)` (J) where all three are evaluated and feasible.
    fn second_difference(&self, c: [usize; 3], a: usize, w: usize) -> Option<f64> {
        if c[a] < w {
            return None;
        }
        let at = |i: usize| {
            let mut p = c;
            p[a] = i;
            self.values.get(&p).copied().flatten()
        };
        Some(at(c[a] - w)? - 2.0 * at(c[a])? + at(c[a] + w)?)
    }

    /// Decides every cell of the level (prune or halve) and starts the next level.
    fn decide_level(&mut self) {
        let incumbent = self.incumbent();
        let target_j = incumbent - self.settings.relative_tolerance * incumbent.abs();
        let step = self.settings.grid_step_m;
        let mut level = self.report.levels.pop().unwrap_or_default();
        let cells: Vec<Cell> = std::mem::take(&mut self.cells)
            .into_iter()
            .filter(|c| !c.is_finest())
            .collect();
        // First the measurements of every cell, and the steepest of the level: the estimate for
        // a cell too close to the boundary to measure its own (fewer than two feasible corners,
        // no second difference).
        let measured: Vec<Measured> = cells.iter().map(|c| self.measure(c)).collect();
        let level_slope = measured.iter().filter_map(|m| m.slope_j_m).fold(0.0, f64::max);
        let level_curvature = measured.iter().filter_map(|m| m.curvature_j_m2).fold(0.0, f64::max);
        let mut children = Vec::new();
        for (cell, m) in cells.iter().zip(&measured) {
            let slope = m.slope_j_m.unwrap_or(level_slope.max(cell.inherited_slope_j_m));
            let curvature = m
                .curvature_j_m2
                .unwrap_or(level_curvature.max(cell.inherited_curvature_j_m2));
            // The local quadratic model of the energy (its own, else its nearest ancestor's): the
            // cell's bound is the model's least value over its grid points (or the least
            // feasible corner, if lower) less the safety factor times the model's largest
            // residual; see `fit_around`.
            let own = self.fit_around(cell);
            level.fitted += usize::from(own.is_some());
            let model = own.or(cell.model);
            let model_bound_j = model.map(|fit| {
                let margin_j = self.settings.safety_factor * fit.max_residual_j;
                (fit.least_in(cell) - margin_j, margin_j, fit)
            });
            let Some(lowest) = m.lowest_j else {
                // Out of reach at every corner: pruned. Rejected during the motion (joint
                // limits, collision: a region the best may sit next to): looked into while the
                // model's (else the parent's) bound could beat the incumbent.
                let bound_j = model_bound_j.map_or(cell.inherited_bound_j, |b| b.0);
                if m.rejected_in_motion && bound_j < target_j {
                    level.refined += 1;
                    level.boundary += 1;
                    children.extend(cell.halves(slope, curvature, bound_j, model));
                } else {
                    level.pruned_infeasible += 1;
                    self.pruned.push(PrunedRegion {
                        lo: cell.lo,
                        hi: cell.hi,
                        bound_j: if m.rejected_in_motion { bound_j } else { f64::INFINITY },
                        model_margin_j: None,
                    });
                }
                continue;
            };
            if !m.all_feasible {
                level.boundary += 1;
            }
            if let Some((model_j, margin_j, fit)) = model_bound_j {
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
                if (0..3).all(|a| cell.hi[a] - cell.lo[a] <= 2) {
                    // The last halving: only the grid points whose own bound could win.
                    for z in cell.lo[2]..=cell.hi[2] {
                        for y in cell.lo[1]..=cell.hi[1] {
                            for x in cell.lo[0]..=cell.hi[0] {
                                let i = [x, y, z];
                                if self.values.contains_key(&i) {
                                    continue;
                                }
                                let point_bound_j = fit.at(i) - margin_j;
                                if point_bound_j >= target_j {
                                    self.pruned.push(PrunedRegion {
                                        lo: i,
                                        hi: i,
                                        bound_j: point_bound_j,
                                        model_margin_j: Some(margin_j),
                                    });
                                } else {
                                    children.push(Cell {
                                        lo: i,
                                        hi: i,
                                        inherited_slope_j_m: slope,
                                        inherited_curvature_j_m2: curvature,
                                        inherited_bound_j: bound_j,
                                        model,
                                    });
                                }
                            }
                        }
                    }
                } else {
                    // Halves whose points the model already puts out of reach of the target are
                    // pruned before their corners are evaluated.
                    for child in cell.halves(slope, curvature, bound_j, model) {
                        let child_bound_j = fit.least_in(&child) - margin_j;
                        if child_bound_j < target_j {
                            children.push(child);
                        } else {
                            self.pruned.push(PrunedRegion {
                                lo: child.lo,
                                hi: child.hi,
                                bound_j: child_bound_j,
                                model_margin_j: Some(margin_j),
                            });
                        }
                    }
                }
                continue;
            }
            let widths_m = [0, 1, 2].map(|a| (cell.hi[a] - cell.lo[a]) as f64 * step);
            let margin_j = if m.all_feasible {
                // The multilinear interpolant of the corners takes its least value at a corner,
                // and a function whose second derivatives are at most M departs from it by at
                // most sum M w_a^2 / 8 inside the cell.
                self.settings.safety_factor * curvature * widths_m.iter().map(|w| w * w).sum::<f64>() / 8.0
            } else {
                // At the feasibility boundary: a slope bound over the farthest a point of the
                // cell is from a feasible corner.
                self.settings.safety_factor * slope * m.reach_m
            };
            if lowest - margin_j < target_j {
                level.refined += 1;
                children.extend(cell.halves(slope, curvature, lowest - margin_j, None));
            } else {
                level.pruned_by_bound += 1;
                self.pruned.push(PrunedRegion {
                    lo: cell.lo,
                    hi: cell.hi,
                    bound_j: lowest - margin_j,
                    model_margin_j: None,
                });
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
        if !(svd.singular_values.min() > FIT_CONDITION_MIN * largest) {
            return None;
        }
        let x = svd.solve(&b, 0.0).ok()?;
        let max_residual_j = (a * &x - b).amax();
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
        quadratic_terms(u).iter().zip(&self.coefficients).map(|(t, c)| t * c).sum()
    }

    /// The model's least value over the grid points of `cell` (J).
    fn least_in(&self, cell: &Cell) -> f64 {
        let mut least = f64::INFINITY;
        for z in cell.lo[2]..=cell.hi[2] {
            for y in cell.lo[1]..=cell.hi[1] {
                for x in cell.lo[0]..=cell.hi[0] {
                    least = least.min(self.at([x, y, z]));
                }
            }
        }
        least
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

    /// Drives the lattice with an analytic energy (`None` where infeasible).
    fn drive(g: &mut GridRefine, max: usize, f: &dyn Fn([f64; 3]) -> Option<f64>) -> Vec<Point> {
        let mut all = Vec::new();
        loop {
            let pts = g.ask(max);
            if pts.is_empty() {
                return all;
            }
            let told: Vec<(Point, Outcome)> = pts
                .iter()
                .map(|p| {
                    let o = match f(p.position_m) {
                        Some(energy_j) => Outcome::Feasible {
                            energy_j,
                            cycle_time_s: Some(1.0),
                        },
                        None => Outcome::Infeasible {
                            stage: "quick".into(),
                            code: "unreachable".into(),
                            detail: String::new(),
                        },
                    };
                    (*p, o)
                })
                .collect();
            g.tell(&told);
            all.extend(pts);
        }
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
