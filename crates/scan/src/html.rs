//! `report.html`: one self-contained page that shows a scan's answer (the 3D energy map per speed,
//! slices with the rejection reasons, distributions, best against worst, the summary).
//!
//! The page is built from the files of an output folder (`summary.json`, `placements.csv`,
//! `heatmap.csv`, the best/worst traces), so the scan and `placement-scan report OUT_DIR` write
//! the same page. It opens offline: plotly.js (vendored, `assets/plotly/`) and the data are inline.
//! The data is compact: columns as arrays with numbers rounded to what a plot can show (0.1 mm,
//! 0.01 J, 1 ms), the infeasible region as a run-length-coded grid of reason codes.

use crate::error::ScanError;
use ps_kinematics::Chain;
use ps_model::{InputError, Pose, Robot};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

/// The report's file name in the output folder.
pub const REPORT_FILE: &str = "report.html";
/// The vendored plotting library (MIT, see `assets/plotly/LICENSE` and `VERSION`).
const PLOTLY_JS: &str = include_str!("../assets/plotly/plotly.min.js");
/// The page around the data; `/*DATA*/`, `/*PLOTLY*/` and `/*APP*/` are replaced.
const PAGE_TEMPLATE: &str = include_str!("../assets/report/page.html");
/// The page's drawing code.
const APP_JS: &str = include_str!("../assets/report/app.js");

/// Decimals kept per quantity: positions to 0.1 mm, energies to 0.01 J, times to 1 ms, speeds to
/// 0.1 mm/s, powers to 0.1 W, probabilities to 1e-4: finer than any plot or table shows.
const POSITION_DECIMALS: usize = 4;
const ENERGY_DECIMALS: usize = 2;
const TIME_DECIMALS: usize = 3;
const SPEED_DECIMALS: usize = 4;
const POWER_DECIMALS: usize = 1;
const RATIO_DECIMALS: usize = 4;
/// The trace samples drawn per curve at most (a 4 ms cycle of 3 s has ~800): longer traces are
/// thinned evenly, keeping the last sample.
const MAX_TRACE_POINTS: usize = 4000;
/// Code of a grid cell without a row in `placements.csv` (the capsule left it out).
const CELL_OUTSIDE_CAPSULE: u8 = 0;
/// Code of a grid cell where some yaw is feasible.
const CELL_FEASIBLE: u8 = 1;
/// The grid cells of the infeasible-region map at most (a 20 mm scan of the bundled robot has
/// 1.4 million); beyond it the map is left out rather than the page growing without bound.
const MAX_REGION_CELLS: u64 = 50_000_000;

/// Feasible placements on the page at most: beyond, every k-th (by energy) is drawn, so that a
/// 5 mm scan's 3.5 million still give a page a browser opens (~9 MB of data).
const MAX_FEASIBLE_ON_PAGE: u64 = 250_000;

/// The candidate grid of the scan, as its settings in `summary.json` define it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct RegionGrid {
    step: f64,
    first: [i64; 3],
    counts: [usize; 3],
}

impl RegionGrid {
    fn of(g: &crate::grid::Grid) -> RegionGrid {
        RegionGrid {
            step: g.step,
            first: g.first_index(),
            counts: g.counts,
        }
    }

    /// The grid, when its cells for `speeds` speeds fit the page's bound.
    fn within_bound(self, speeds: usize) -> Option<RegionGrid> {
        (self.len().saturating_mul(speeds.max(1) as u64) <= MAX_REGION_CELLS).then_some(self)
    }

    fn len(&self) -> u64 {
        self.counts.iter().map(|&c| c as u64).product()
    }

    /// The cell (x fastest) of a grid point, `None` off the grid.
    fn cell_of(&self, p: [f64; 3]) -> Option<usize> {
        let mut k = 0;
        for a in (0..3).rev() {
            let i = grid_index(p[a], self.step) - self.first[a];
            if i < 0 || i as usize >= self.counts[a] {
                return None;
            }
            k = k * self.counts[a] + i as usize;
        }
        Some(k)
    }
}

/// The region map's cells, filled row by row: as `placements.csv` is read, or by the scan as it
/// writes the rows ([`RegionCells::for_job`]), so that its page need not read the rejected rows
/// back. Either way the same rows in the same order give the same cells and reason codes.
pub(crate) struct RegionCells {
    grid: Option<RegionGrid>,
    /// The status of each reason code, in order of first appearance.
    reasons: Vec<String>,
    /// Per speed, one code per grid cell; `None` once a row was off the grid (the tables and
    /// summary disagree: the map is left out).
    cells: Option<Vec<Vec<u8>>>,
    speeds: usize,
}

impl RegionCells {
    fn new(grid: Option<RegionGrid>, speeds: usize) -> RegionCells {
        RegionCells {
            grid,
            reasons: vec!["outside_capsule".into(), "feasible".into()],
            cells: grid.map(|g| vec![vec![CELL_OUTSIDE_CAPSULE; g.len() as usize]; speeds]),
            speeds,
        }
    }

    /// Empty cells for the rows of `job`, speeds in the job's order (as `summary.json` lists them).
    pub(crate) fn for_job(job: &crate::ScanJob) -> RegionCells {
        let speeds = job.scene.speed_labels.len();
        RegionCells::new(RegionGrid::of(&job.grid).within_bound(speeds), speeds)
    }

    /// One more speed (a label the summary does not list).
    fn add_speed(&mut self) {
        if let (Some(c), Some(g)) = (self.cells.as_mut(), self.grid.as_ref()) {
            c.push(vec![CELL_OUTSIDE_CAPSULE; g.len() as usize]);
        }
        self.speeds += 1;
    }

    /// A row at grid point `position` of speed `speed` with status `status` (`feasible` or the
    /// rejection's reason); an error when a file has more distinct statuses than the page codes.
    pub(crate) fn add(&mut self, position: [f64; 3], speed: usize, status: &str) -> Result<(), String> {
        let code = if status == "feasible" {
            CELL_FEASIBLE
        } else {
            match self.reasons.iter().position(|r| r == status) {
                Some(k) => k as u8,
                // More reasons than letters would be a different program's file.
                None if self.reasons.len() < 26 => {
                    self.reasons.push(status.to_string());
                    (self.reasons.len() - 1) as u8
                }
                None => return Err("too many distinct status values".into()),
            }
        };
        if let (Some(c), Some(g)) = (self.cells.as_mut(), self.grid.as_ref()) {
            match g.cell_of(position) {
                // The first yaw's reason, unless some yaw is feasible.
                Some(k) => {
                    let cell = &mut c[speed][k];
                    if *cell == CELL_OUTSIDE_CAPSULE || code == CELL_FEASIBLE {
                        *cell = code;
                    }
                }
                None => self.cells = None,
            }
        }
        Ok(())
    }

    fn into_region(self) -> Option<Region> {
        let cells = self.cells?;
        self.grid.map(|g| Region {
            step_m: g.step,
            origin: g.first,
            counts: g.counts,
            reasons: self.reasons,
            cells,
        })
    }
}

fn region_grid(summary: &Value) -> Option<RegionGrid> {
    let s = &summary["settings"];
    let step = s["grid_m"].as_f64()?;
    let corner = |key: &str| -> Option<nalgebra::Vector3<f64>> {
        let v = s["bounds_m"][key].as_array()?;
        Some(nalgebra::Vector3::new(
            v.first()?.as_f64()?,
            v.get(1)?.as_f64()?,
            v.get(2)?.as_f64()?,
        ))
    };
    let g = crate::grid::Grid::new(corner("min")?, corner("max")?, step).ok()?;
    Some(RegionGrid::of(&g))
}

/// The robot drawn for scale: the origins of the joint frames and the flange in the base frame
/// (a polyline from the base), at one joint vector.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSketch {
    pub points_in_base_m: Vec<[f64; 3]>,
    /// What pose it is (for the legend).
    pub pose: String,
}

impl RobotSketch {
    /// The joint origins and the flange of `robot` at `q_rad` (its length must be the robot's dof).
    pub fn at(robot: &Robot, q_rad: &[f64], pose: impl Into<String>) -> Option<RobotSketch> {
        let chain = Chain::new(robot);
        let mut bodies = vec![Pose::IDENTITY; chain.dof() + 1];
        chain.body_poses(q_rad, &mut bodies).ok()?;
        let flange = chain.tip_pose(q_rad).ok()?;
        let mut points_in_base_m = vec![[0.0; 3]];
        points_in_base_m.extend(bodies[1..].iter().chain([&flange]).map(|p| {
            let t = p.translation;
            [t.x, t.y, t.z]
        }));
        points_in_base_m
            .iter()
            .flatten()
            .all(|v| v.is_finite())
            .then(|| RobotSketch {
                points_in_base_m,
                pose: pose.into(),
            })
    }

    /// At the first sample of the best placement's trace in `dir` (the first speed's), else at
    /// the zero pose.
    pub fn at_best_start(robot: &Robot, dir: &Path, summary: &Value) -> Option<RobotSketch> {
        let q = first_trace(summary).and_then(|file| first_joints(&dir.join(file), robot.dof()));
        match q {
            Some(q) => RobotSketch::at(robot, &q, "at the best placement's first path point"),
            None => RobotSketch::at(robot, &vec![0.0; robot.dof()], "zero pose"),
        }
    }
}

/// The robot of the wireframe for a finished output folder `dir`: `robot_urdf` when given, else
/// the URDF its `summary` records, when that file is still there with the same SHA-256. `None`
/// when neither can be loaded (the rest of the page does not need it), with the reason for
/// the user.
pub fn recorded_robot_sketch(
    dir: &Path,
    summary: &Value,
    robot_urdf: Option<&Path>,
    package_paths: &[std::path::PathBuf],
) -> (Option<RobotSketch>, Option<String>) {
    let recorded = summary["inputs"]["urdf"]["path"].as_str().map(std::path::PathBuf::from);
    let path = match (robot_urdf, recorded) {
        (Some(p), _) => p.to_path_buf(),
        (None, Some(p)) => {
            let then = summary["inputs"]["urdf"]["sha256"].as_str().unwrap_or("");
            if crate::report::InputRecord::file(&p).sha256 != then {
                let why = format!(
                    "{} is gone or changed since the scan: the report draws no robot (give --robot URDF)",
                    p.display()
                );
                return (None, Some(why));
            }
            p
        }
        (None, None) => return (None, None),
    };
    let options = ps_model::UrdfOptions {
        tip: None,
        package_paths: package_paths.to_vec(),
        ..Default::default()
    };
    match ps_model::load_urdf(&path, &options) {
        Ok(robot) => (RobotSketch::at_best_start(&robot, dir, summary), None),
        Err(e) => (None, Some(format!("the report draws no robot: {e}"))),
    }
}

/// The best trace of the first speed that has one.
fn first_trace(summary: &Value) -> Option<String> {
    summary["per_speed"]
        .as_array()?
        .iter()
        .find_map(|s| s["traces"]["best"]["file"].as_str().map(String::from))
}

/// `q1..qN` of a trace's first row.
fn first_joints(trace: &Path, dof: usize) -> Option<Vec<f64>> {
    let mut r = csv::Reader::from_path(trace).ok()?;
    let headers = r.headers().ok()?.clone();
    let row = r.records().next()?.ok()?;
    (1..=dof)
        .map(|i| {
            let k = headers.iter().position(|h| h == format!("q{i}"))?;
            row.get(k)?.parse::<f64>().ok()
        })
        .collect()
}

/// Reads `summary.json` of an output folder.
pub fn read_summary(dir: &Path) -> Result<Value, ScanError> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        InputError::new(
            &path,
            "the file",
            format!("cannot be read: {e}"),
            "give the output folder of a scan (it holds summary.json, placements.csv, heatmap.csv)",
        )
    })?;
    let summary: Value = serde_json::from_str(&text).map_err(|e| {
        InputError::new(
            &path,
            format!("line {}", e.line()),
            format!("is not valid JSON: {e}"),
            "re-run the scan to write it again",
        )
    })?;
    if !summary["per_speed"].is_array() || !summary["settings"].is_object() {
        return Err(InputError::new(
            &path,
            "per_speed / settings",
            "is not a placement-scan summary (no per_speed list or settings)",
            "give the output folder of a placement-scan scan",
        )
        .into());
    }
    Ok(summary)
}

/// Builds `report.html` from the output folder `dir` (see the module doc); `robot` draws the
/// robot's wireframe when given.
pub fn build_report(dir: &Path, summary: &Value, robot: Option<&RobotSketch>) -> Result<String, ScanError> {
    build_report_with(dir, summary, robot, None)
}

/// [`build_report`] with the region map's cells already known (the scan's own, filled as it
/// wrote the rows): the same page, without reading the rejected rows back.
pub(crate) fn build_report_with(
    dir: &Path,
    summary: &Value,
    robot: Option<&RobotSketch>,
    known: Option<RegionCells>,
) -> Result<String, ScanError> {
    let tables = read_tables_thinned(dir, summary, MAX_FEASIBLE_ON_PAGE, known)?;
    let mut summary = summary.clone();
    // The per-placement list of the uncertainty study is in heatmap.csv too: keep the page small.
    if let Some(list) = summary["uncertainty"]["per_speed"].as_array_mut() {
        for s in list {
            if let Some(o) = s.as_object_mut() {
                o.remove("placements");
            }
        }
    }
    let mut data = String::with_capacity(1 << 20);
    data.push('{');
    let _ = write!(data, "\"plotly_version\":{},", json_str(plotly_version()));
    let _ = write!(data, "\"summary\":{},", summary);
    let _ = write!(data, "\"energy_column\":{},", json_str(&tables.energy_column));
    data.push_str("\"speeds\":");
    push_strings(&mut data, &tables.speeds);
    let _ = write!(data, ",\"feasible_stride\":{}", tables.feasible_stride);
    data.push_str(",\"feasible\":");
    tables.feasible.push_json(&mut data);
    data.push_str(",\"region\":");
    match &tables.region {
        Some(r) => r.push_json(&mut data),
        None => data.push_str("null"),
    }
    data.push_str(",\"traces\":[");
    let speeds = summary["per_speed"].as_array().cloned().unwrap_or_default();
    let mut first = true;
    for s in &speeds {
        let (Some(best), Some(worst)) = (
            s["traces"]["best"]["file"].as_str(),
            s["traces"]["worst"]["file"].as_str(),
        ) else {
            continue;
        };
        if !first {
            data.push(',');
        }
        first = false;
        let _ = write!(data, "{{\"speed\":{},\"best\":", s["speed"]);
        read_trace(&dir.join(best))?.push_json(&mut data);
        data.push_str(",\"worst\":");
        read_trace(&dir.join(worst))?.push_json(&mut data);
        for (key, which) in [("best_axes", "best"), ("worst_axes", "worst")] {
            let _ = write!(data, ",\"{key}\":");
            let axes = s[which]["index"].as_u64().and_then(|i| tables.axis_energies.get(&i));
            match axes {
                Some(a) => push_numbers(&mut data, a, ENERGY_DECIMALS),
                None => data.push_str("null"),
            }
        }
        data.push('}');
    }
    data.push_str("],\"robot\":");
    match robot {
        Some(r) => {
            data.push_str("{\"points\":[");
            for (k, p) in r.points_in_base_m.iter().enumerate() {
                if k > 0 {
                    data.push(',');
                }
                push_numbers(&mut data, p, POSITION_DECIMALS);
            }
            let _ = write!(data, "],\"pose\":{}}}", json_str(&r.pose));
        }
        None => data.push_str("null"),
    }
    data.push('}');
    // Inline JSON inside <script>: `</` would end the element early.
    let data = data.replace("</", "<\\/");
    Ok(PAGE_TEMPLATE
        .replacen("/*PLOTLY*/", PLOTLY_JS, 1)
        .replacen("/*APP*/", APP_JS, 1)
        .replacen("/*DATA*/", &data, 1))
}

/// The embedded plotly.js, for other pages of the program (the search's report).
pub fn plotly_js() -> &'static str {
    PLOTLY_JS
}

/// The version of the embedded plotly.js (from its banner).
pub fn plotly_version() -> &'static str {
    PLOTLY_JS
        .split_once("plotly.js v")
        .and_then(|(_, r)| r.split_whitespace().next())
        .unwrap_or("unknown")
}

/// Writes `report.html` for the output folder `dir` into `out` (atomically); returns its size in bytes.
pub fn write_report(dir: &Path, out: &Path, robot: Option<&RobotSketch>) -> Result<u64, ScanError> {
    let summary = read_summary(dir)?;
    let page = build_report(dir, &summary, robot)?;
    ps_model::io::write_atomically(out, |w| std::io::Write::write_all(w, page.as_bytes()))?;
    Ok(page.len() as u64)
}

/// Feasible placements as columns.
#[derive(Default)]
pub(crate) struct Feasible {
    pub(crate) x: Vec<f64>,
    pub(crate) y: Vec<f64>,
    pub(crate) z: Vec<f64>,
    pub(crate) yaw_deg: Vec<f64>,
    pub(crate) speed: Vec<f64>,
    pub(crate) energy_j: Vec<f64>,
    pub(crate) cycle_time_s: Vec<f64>,
    pub(crate) energy_mean_j: Option<Vec<f64>>,
    pub(crate) p_near_best: Option<Vec<f64>>,
}

impl Feasible {
    fn push_json(&self, out: &mut String) {
        let columns: [(&str, &[f64], usize); 7] = [
            ("x", &self.x, POSITION_DECIMALS),
            ("y", &self.y, POSITION_DECIMALS),
            ("z", &self.z, POSITION_DECIMALS),
            ("yaw", &self.yaw_deg, RATIO_DECIMALS),
            ("speed", &self.speed, 0),
            ("e", &self.energy_j, ENERGY_DECIMALS),
            ("t", &self.cycle_time_s, TIME_DECIMALS),
        ];
        out.push('{');
        for (name, col, decimals) in columns {
            let _ = write!(out, "\"{name}\":");
            push_numbers(out, col, decimals);
            out.push(',');
        }
        for (name, col, decimals) in [
            ("em", &self.energy_mean_j, ENERGY_DECIMALS),
            ("p", &self.p_near_best, RATIO_DECIMALS),
        ] {
            let _ = write!(out, "\"{name}\":");
            match col {
                Some(c) => push_numbers(out, c, decimals),
                None => out.push_str("null"),
            }
            out.push(',');
        }
        out.pop();
        out.push('}');
    }
}

/// The grid of candidate origins per speed, one reason code per cell (see [`CELL_FEASIBLE`]).
pub(crate) struct Region {
    step_m: f64,
    /// Integer grid coordinates (multiples of the step) of the first cell.
    origin: [i64; 3],
    counts: [usize; 3],
    reasons: Vec<String>,
    /// Per speed, the cells in x-fastest order.
    cells: Vec<Vec<u8>>,
}

impl Region {
    fn push_json(&self, out: &mut String) {
        let _ = write!(out, "{{\"step\":{},\"origin\":", self.step_m);
        push_numbers(out, &self.origin.map(|v| v as f64), 0);
        out.push_str(",\"counts\":");
        push_numbers(out, &self.counts.map(|v| v as f64), 0);
        out.push_str(",\"reasons\":");
        push_strings(out, &self.reasons);
        out.push_str(",\"cells\":[");
        for (k, cells) in self.cells.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            out.push('"');
            push_run_length(out, cells);
            out.push('"');
        }
        out.push_str("]}");
    }
}

/// Run-length code: `<count><letter>` per run, the letter `a` + code (count 1 is left out).
fn push_run_length(out: &mut String, cells: &[u8]) {
    let mut k = 0;
    while k < cells.len() {
        let c = cells[k];
        let run = cells[k..].iter().take_while(|&&v| v == c).count();
        if run > 1 {
            let _ = write!(out, "{run}");
        }
        out.push((b'a' + c) as char);
        k += run;
    }
}

pub(crate) struct Tables {
    pub(crate) energy_column: String,
    pub(crate) speeds: Vec<String>,
    pub(crate) feasible: Feasible,
    pub(crate) region: Option<Region>,
    /// Per-axis energies of the placements the summary names (best and worst), by index.
    pub(crate) axis_energies: HashMap<u64, Vec<f64>>,
    /// Every how many feasible rows one is on the page (1: all).
    pub(crate) feasible_stride: u64,
}

fn csv_error(path: &Path, e: impl std::fmt::Display) -> ScanError {
    InputError::new(
        path,
        "the table",
        format!("cannot be read: {e}"),
        "re-run the scan to write the output folder again",
    )
    .into()
}

fn column(path: &Path, headers: &csv::ByteRecord, name: &str) -> Result<usize, ScanError> {
    headers.iter().position(|h| h == name.as_bytes()).ok_or_else(|| {
        InputError::new(
            path,
            format!("column `{name}`"),
            "is missing from the header",
            "re-run the scan to write the output folder again",
        )
        .into()
    })
}

fn field_f64(path: &Path, row: &csv::ByteRecord, k: usize, name: &str, line: u64) -> Result<f64, ScanError> {
    let text = std::str::from_utf8(row.get(k).unwrap_or_default()).unwrap_or("");
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(InputError::new(
            path,
            format!("line {line}, column `{name}`"),
            format!("`{text}` is not a finite number"),
            "re-run the scan to write the output folder again",
        )
        .into()),
    }
}

/// The grid index of a coordinate that is a multiple of the grid step.
fn grid_index(v: f64, step: f64) -> i64 {
    (v / step).round() as i64
}

/// Reads `placements.csv` (and the uncertainty columns of `heatmap.csv`).
pub(crate) fn read_tables(dir: &Path, summary: &Value) -> Result<Tables, ScanError> {
    read_tables_thinned(dir, summary, MAX_FEASIBLE_ON_PAGE, None)
}

/// [`read_tables`] with at most about `max_feasible` feasible placements kept. With `known`, the
/// region map's cells of every row (the scan's own, see [`RegionCells::for_job`]), only the
/// feasible rows are read: the scan writes them first, and the rejected rows, most of the file,
/// are not parsed again. `known` cells of another grid or other speeds than the summary's are
/// not used.
fn read_tables_thinned(
    dir: &Path,
    summary: &Value,
    max_feasible: u64,
    known: Option<RegionCells>,
) -> Result<Tables, ScanError> {
    let path = dir.join("placements.csv");
    let mut reader = csv::Reader::from_path(&path).map_err(|e| csv_error(&path, e))?;
    let headers = reader.byte_headers().map_err(|e| csv_error(&path, e))?.clone();
    let energy_column = if headers.iter().any(|h| h == b"energy_j") {
        "energy_j"
    } else {
        "energy_mech_j"
    };
    let prefix = energy_column.trim_end_matches("_j");
    let col = |n: &str| column(&path, &headers, n);
    let (ci, cx, cy, cz, cyaw, cspeed, cstatus, ce, ct) = (
        col("index")?,
        col("x")?,
        col("y")?,
        col("z")?,
        col("yaw_deg")?,
        col("speed")?,
        col("status")?,
        col(energy_column)?,
        col("cycle_time_s")?,
    );
    let axis_columns: Vec<usize> = (1..)
        .map_while(|i| {
            headers
                .iter()
                .position(|h| h == format!("{prefix}_axis{i}_j").as_bytes())
        })
        .collect();
    let named: Vec<u64> = summary["per_speed"]
        .as_array()
        .into_iter()
        .flatten()
        .flat_map(|s| [s["best"]["index"].as_u64(), s["worst"]["index"].as_u64()])
        .flatten()
        .collect();
    let mut speeds: Vec<String> = summary["settings"]["speeds"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|s| s.as_str().map(String::from))
        .collect();
    // The scan's grid (from its settings), when its cells fit the page's bound.
    let grid = region_grid(summary).and_then(|g| g.within_bound(speeds.len()));
    let known = known.filter(|k| k.grid == grid && k.speeds == speeds.len());
    let feasible_only = known.is_some();
    let mut cells = known.unwrap_or_else(|| RegionCells::new(grid, speeds.len()));
    // Every `stride`-th feasible row (rows are sorted by energy, so the thinned set keeps the
    // distribution): a page of at most MAX_FEASIBLE_ON_PAGE points.
    let total_feasible = summary["counts"]["simulated"].as_u64().unwrap_or(0);
    let stride = total_feasible.div_ceil(max_feasible.max(1)).max(1);
    let mut feasible_seen: u64 = 0;
    let mut feasible = Feasible::default();
    let mut axis_energies = HashMap::new();
    let mut row = csv::ByteRecord::new();
    let mut line = 1;
    while reader.read_byte_record(&mut row).map_err(|e| csv_error(&path, e))? {
        line += 1;
        let f = |k: usize, n: &str| field_f64(&path, &row, k, n, line);
        let feasible_row = row.get(cstatus) == Some(b"feasible".as_slice());
        if feasible_only && !feasible_row {
            break;
        }
        let (x, y, z) = (f(cx, "x")?, f(cy, "y")?, f(cz, "z")?);
        let speed_label = String::from_utf8_lossy(row.get(cspeed).unwrap_or_default());
        let speed = match speeds.iter().position(|s| *s == speed_label) {
            Some(k) => k,
            None => {
                speeds.push(speed_label.into_owned());
                cells.add_speed();
                speeds.len() - 1
            }
        };
        if feasible_row {
            let index = f(ci, "index")?;
            if feasible_seen.is_multiple_of(stride) {
                feasible.x.push(x);
                feasible.y.push(y);
                feasible.z.push(z);
                feasible.yaw_deg.push(f(cyaw, "yaw_deg")?);
                feasible.speed.push(speed as f64);
                feasible.energy_j.push(f(ce, energy_column)?);
                feasible.cycle_time_s.push(f(ct, "cycle_time_s")?);
            }
            feasible_seen += 1;
            if named.contains(&(index as u64)) {
                let axes = axis_columns
                    .iter()
                    .map(|&k| f(k, "axis energy"))
                    .collect::<Result<_, _>>()?;
                axis_energies.insert(index as u64, axes);
            }
        }
        if !feasible_only {
            let status = String::from_utf8_lossy(row.get(cstatus).unwrap_or_default());
            cells
                .add([x, y, z], speed, &status)
                .map_err(|e| csv_error(&path, format!("line {line}: {e}")))?;
        }
    }
    if feasible_seen != total_feasible {
        return Err(csv_error(
            &path,
            format!("{feasible_seen} feasible rows, summary.json counts {total_feasible}; the files are from different scans"),
        ));
    }
    let region = cells.into_region();
    read_uncertainty_columns(dir, &mut feasible, stride, total_feasible)?;
    Ok(Tables {
        energy_column: energy_column.into(),
        speeds,
        feasible,
        region,
        axis_energies,
        feasible_stride: stride,
    })
}

/// `energy_mean_j` and `p_near_best` of `heatmap.csv` (written with `--uncertainty`), whose
/// rows are the feasible rows of `placements.csv` in the same order.
fn read_uncertainty_columns(dir: &Path, feasible: &mut Feasible, stride: u64, total: u64) -> Result<(), ScanError> {
    let path = dir.join("heatmap.csv");
    let mut reader = csv::Reader::from_path(&path).map_err(|e| csv_error(&path, e))?;
    let headers = reader.byte_headers().map_err(|e| csv_error(&path, e))?.clone();
    let (Some(cm), Some(cp)) = (
        headers.iter().position(|h| h == b"energy_mean_j"),
        headers.iter().position(|h| h == b"p_near_best"),
    ) else {
        return Ok(());
    };
    let (mut mean, mut p) = (Vec::new(), Vec::new());
    let mut row = csv::ByteRecord::new();
    // An empty field (not re-evaluated, and not provably far from the best) is NaN: no colour.
    let opt = |b: Option<&[u8]>| {
        std::str::from_utf8(b.unwrap_or_default())
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let mut rows: u64 = 0;
    while reader.read_byte_record(&mut row).map_err(|e| csv_error(&path, e))? {
        if rows.is_multiple_of(stride) {
            mean.push(opt(row.get(cm)));
            p.push(opt(row.get(cp)));
        }
        rows += 1;
    }
    if rows != total {
        return Err(csv_error(
            &path,
            format!("{rows} rows, placements.csv has {total} feasible ones; the two tables are from different scans"),
        ));
    }
    feasible.energy_mean_j = Some(mean);
    feasible.p_near_best = Some(p);
    Ok(())
}

/// The columns of a trace the page draws.
pub(crate) struct Trace {
    pub(crate) t: Vec<f64>,
    pub(crate) x: Vec<f64>,
    pub(crate) y: Vec<f64>,
    pub(crate) z: Vec<f64>,
    pub(crate) v_tcp: Vec<f64>,
    pub(crate) power: Vec<f64>,
    pub(crate) energy: Vec<f64>,
}

impl Trace {
    fn push_json(&self, out: &mut String) {
        let columns: [(&str, &[f64], usize); 7] = [
            ("t", &self.t, TIME_DECIMALS),
            ("x", &self.x, POSITION_DECIMALS),
            ("y", &self.y, POSITION_DECIMALS),
            ("z", &self.z, POSITION_DECIMALS),
            ("v", &self.v_tcp, SPEED_DECIMALS),
            ("p", &self.power, POWER_DECIMALS),
            ("e", &self.energy, ENERGY_DECIMALS),
        ];
        out.push('{');
        for (k, (name, col, decimals)) in columns.into_iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            let _ = write!(out, "\"{name}\":");
            push_numbers(out, col, decimals);
        }
        out.push('}');
    }
}

pub(crate) fn read_trace(path: &Path) -> Result<Trace, ScanError> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, e))?;
    let headers = reader.byte_headers().map_err(|e| csv_error(path, e))?.clone();
    let power_column = if headers.iter().any(|h| h == b"p_total") {
        "p_total"
    } else {
        "p_mech_total"
    };
    let energy_column = if headers.iter().any(|h| h == b"energy") {
        "energy"
    } else {
        "energy_mech"
    };
    let names = ["t", "x", "y", "z", "v_tcp", power_column, energy_column];
    let cols = names
        .iter()
        .map(|n| column(path, &headers, n))
        .collect::<Result<Vec<_>, _>>()?;
    let mut data: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut row = csv::ByteRecord::new();
    let mut line = 1;
    while reader.read_byte_record(&mut row).map_err(|e| csv_error(path, e))? {
        line += 1;
        for (k, &c) in cols.iter().enumerate() {
            data[k].push(field_f64(path, &row, c, names[k], line)?);
        }
    }
    let n = data[0].len();
    let stride = n.div_ceil(MAX_TRACE_POINTS).max(1);
    let thin = |v: &Vec<f64>| -> Vec<f64> {
        let mut out: Vec<f64> = v.iter().step_by(stride).copied().collect();
        if stride > 1 && !(n - 1).is_multiple_of(stride) {
            out.extend(v.last());
        }
        out
    };
    let d: Vec<Vec<f64>> = data.iter().map(thin).collect();
    let [t, x, y, z, v_tcp, power, energy]: [Vec<f64>; 7] = d.try_into().unwrap_or_default();
    Ok(Trace {
        t,
        x,
        y,
        z,
        v_tcp,
        power,
        energy,
    })
}

/// A JSON string literal.
fn json_str(s: &str) -> String {
    Value::String(s.to_string()).to_string()
}

fn push_strings(out: &mut String, items: &[String]) {
    out.push('[');
    for (k, s) in items.iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        out.push_str(&json_str(s));
    }
    out.push(']');
}

/// A JSON array of numbers rounded to `decimals`, trailing zeros dropped; NaN as `null`.
fn push_numbers(out: &mut String, values: &[f64], decimals: usize) {
    out.push('[');
    let mut buf = String::new();
    for (k, v) in values.iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        if !v.is_finite() {
            out.push_str("null");
            continue;
        }
        buf.clear();
        let _ = write!(buf, "{:.decimals$}", ps_model::decimal::Fixed(*v));
        let mut s = buf.as_str();
        if s.contains('.') {
            s = s.trim_end_matches('0').trim_end_matches('.');
        }
        out.push_str(if s == "-0" { "0" } else { s });
    }
    out.push(']');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_rounded_and_trimmed() {
        let mut s = String::new();
        push_numbers(&mut s, &[1.23456, -0.00001, 2.0, f64::NAN, -1.5, 1e-9], 2);
        assert_eq!(s, "[1.23,0,2,null,-1.5,0]");
    }

    /// The bundled robot scanned on a 15 cm grid into `out` in the returned folder: the job, the
    /// folder and its summary.
    fn scan_of_the_bundled_robot() -> (crate::ScanJob, tempfile::TempDir, Value) {
        scan_of_the_bundled_robot_at(0.15, Vec::new(), vec![0.0])
    }

    /// The bundled robot scanned on a `grid_step_m` grid at `speeds` (empty: the path's own)
    /// and `yaws_rad` into `out` in the returned folder: the job, the folder and its summary.
    fn scan_of_the_bundled_robot_at(
        grid_step_m: f64,
        speeds: Vec<ps_motion::Speed>,
        yaws_rad: Vec<f64>,
    ) -> (crate::ScanJob, tempfile::TempDir, Value) {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut config = crate::ScanConfig::new(repo.join("robots/irb1600/irb1600_10_12.urdf"));
        config.grid_step_m = grid_step_m;
        config.scene.speeds = speeds;
        config.yaws_rad = yaws_rad;
        let job = crate::ScanJob::load(&config).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        crate::scan_to_dir(&job, &out, &|_| {}, &std::sync::atomic::AtomicBool::new(false)).unwrap();
        let summary = read_summary(&out).unwrap();
        (job, dir, summary)
    }

    /// A large scan's page keeps every k-th feasible row by energy: the lowest is kept, the
    /// count is bounded, and the kept energies are the k-th ones of the sorted table.
    #[test]
    fn a_large_scan_is_thinned_by_energy_rank() {
        let (_job, dir, summary) = scan_of_the_bundled_robot();
        let out = dir.path().join("out");
        let all = read_tables(&out, &summary).unwrap();
        let n = all.feasible.energy_j.len();
        assert_eq!(all.feasible_stride, 1);
        assert!(n > 40, "{n} feasible: too few to thin");
        let max = (n / 4) as u64;
        let thin = read_tables_thinned(&out, &summary, max, None).unwrap();
        let k = thin.feasible_stride as usize;
        assert_eq!(k, n.div_ceil(max as usize));
        assert!(thin.feasible.energy_j.len() as u64 <= max);
        let expected: Vec<f64> = all.feasible.energy_j.iter().step_by(k).copied().collect();
        assert_eq!(thin.feasible.energy_j, expected);
        assert_eq!(
            thin.feasible.energy_j[0],
            summary["per_speed"][0]["best"]["energy_j"].as_f64().unwrap()
        );
        // The region map does not depend on the thinning.
        assert_eq!(thin.region.unwrap().cells, all.region.unwrap().cells);
    }

    /// The scan's page, built with the region map it filled while writing the rows, is the page
    /// `placement-scan report` builds from the folder alone, byte for byte; and the cells a scan
    /// passes are what the page shows (the rejected rows are not read again).
    #[test]
    fn the_scans_page_is_the_page_of_its_folder() {
        let (job, dir, summary) = scan_of_the_bundled_robot();
        let out = dir.path().join("out");
        let robot = RobotSketch::at_best_start(&job.scene.setup().robot, &out, &summary);
        let from_folder = build_report(&out, &summary, robot.as_ref()).unwrap();
        let written = std::fs::read_to_string(out.join(REPORT_FILE)).unwrap();
        assert!(
            written == from_folder,
            "the scan's report.html differs from the folder's page"
        );
        let from_disk = read_tables(&out, &summary).unwrap().region.unwrap();
        let reasons = from_disk.reasons.len();
        assert!(
            reasons > 3,
            "{reasons} codes: the scan should reject for several reasons"
        );
        // Cells that no row filled: the page takes them as they are.
        let empty = read_tables_thinned(&out, &summary, MAX_FEASIBLE_ON_PAGE, Some(RegionCells::for_job(&job)))
            .unwrap()
            .region
            .unwrap();
        assert!(empty.cells.iter().flatten().all(|&c| c == CELL_OUTSIDE_CAPSULE));
        assert_eq!(empty.cells.len(), from_disk.cells.len());
        // Cells of another grid are not used.
        let mut other = job.clone();
        other.grid = crate::grid::Grid::new(job.grid.min, job.grid.max, 0.2).unwrap();
        let fallback = read_tables_thinned(&out, &summary, MAX_FEASIBLE_ON_PAGE, Some(RegionCells::for_job(&other)))
            .unwrap()
            .region
            .unwrap();
        assert_eq!(fallback.cells, from_disk.cells);
        assert_eq!(fallback.reasons, from_disk.reasons);
    }

    /// With two speeds and two yaws the scan's page is still the page `placement-scan report`
    /// builds from the folder, byte for byte: the sink's region map (one cell per grid point,
    /// over every yaw and speed) and the per-speed sections are the folder's.
    #[test]
    fn the_page_of_a_scan_of_two_speeds_and_two_yaws_is_the_page_of_its_folder() {
        let speeds = vec![ps_motion::Speed::Tcp(0.5), ps_motion::Speed::Tcp(1.0)];
        let yaws_rad = vec![0.0, 90f64.to_radians()];
        let (job, dir, summary) = scan_of_the_bundled_robot_at(0.15, speeds, yaws_rad);
        let out = dir.path().join("out");
        // The scan really has both speeds and both yaws, each with feasible placements.
        let per_speed = summary["per_speed"].as_array().unwrap();
        assert_eq!(per_speed.len(), 2, "{}", summary["per_speed"]);
        let tables = read_tables(&out, &summary).unwrap();
        // The page's speed column is the index into the summary's speeds.
        for (speed, label) in [(0.0, "v500"), (1.0, "v1000")] {
            assert_eq!(per_speed[speed as usize]["speed"], label, "{}", summary["per_speed"]);
            for yaw_deg in [0.0, 90.0] {
                let n = (0..tables.feasible.energy_j.len())
                    .filter(|&i| tables.feasible.speed[i] == speed && tables.feasible.yaw_deg[i] == yaw_deg)
                    .count();
                assert!(n > 0, "no feasible row at {label}, yaw {yaw_deg} deg");
            }
        }
        let robot = RobotSketch::at_best_start(&job.scene.setup().robot, &out, &summary);
        let from_folder = build_report(&out, &summary, robot.as_ref()).unwrap();
        let written = std::fs::read_to_string(out.join(REPORT_FILE)).unwrap();
        if written != from_folder {
            let at = written
                .bytes()
                .zip(from_folder.bytes())
                .position(|(a, b)| a != b)
                .unwrap_or(0);
            let lo = at.saturating_sub(80);
            panic!(
                "the scan's report.html differs from the folder's page at byte {at}:\n scan:   {}\n folder: {}",
                &written[lo..(at + 80).min(written.len())],
                &from_folder[lo..(at + 80).min(from_folder.len())]
            );
        }
    }

    #[test]
    fn run_length_code_decodes_back() {
        let cells = [0u8, 0, 0, 1, 2, 2, 0];
        let mut s = String::new();
        push_run_length(&mut s, &cells);
        assert_eq!(s, "3ab2ca");
    }
}
