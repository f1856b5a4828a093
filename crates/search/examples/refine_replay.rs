//! `refine` replayed against an exhaustive scan's `placements.csv` instead of the simulator: the
//! lattice asks its candidates, and each is told the outcome the scan recorded at that grid point
//! (every point refine evaluates is one of the scan's). Nothing is simulated, so a run over the
//! 20 mm case takes seconds: the tool to measure a pruning rule against the whole landscape.
//!
//! ```sh
//! placement-scan scan robots/irb1600/irb1600_10_12.urdf --speed v1000 --grid 20mm --out scan20
//! cargo run --release -p ps-search --example refine_replay -- scan20/placements.csv 20mm
//! ```
//!
//! The scan must be of one speed and one yaw with `--rejected all` (the default), so that every
//! grid point has a row. The box is the scan's (`settings.bounds_m` of the `summary.json` beside
//! the placements; else the extent of the rows, which can shift refine's coarse lattice). Prints the exhaustive counts, refine's counts
//! (evaluations, full simulations: past the quick check, feasible), its best, and per level the
//! cells and what became of them.

use ps_search::refine::GridRefine;
use ps_search::{Optimizer, Outcome, RefineSettings, SearchSpace};
use std::collections::HashMap;

/// A grid point's key: its coordinates in whole micrometres (the scan prints them from whole
/// nanometres, so rounding to micrometres is exact for any grid of 1 µm or coarser).
fn key(p: [f64; 3]) -> [i64; 3] {
    p.map(|x| (x * 1e6).round() as i64)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(csv_path), Some(grid)) = (args.get(1), args.get(2)) else {
        return Err("usage: refine_replay PLACEMENTS.csv GRID (e.g. 20mm or 0.02)".into());
    };
    let grid_step_m = match grid.strip_suffix("mm") {
        Some(mm) => mm.parse::<f64>()? * 1e-3,
        None => grid.parse::<f64>()?,
    };
    let mut reader = csv::Reader::from_path(csv_path)?;
    let header = reader.headers()?.clone();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("{csv_path}: no column {name}"))
    };
    let [cx, cy, cz] = [column("x")?, column("y")?, column("z")?];
    let (status, detail) = (column("status")?, column("detail")?);
    let energy = header
        .iter()
        .position(|h| h == "energy_j" || h == "energy_mech_j")
        .ok_or("no energy column")?;
    let mut outcomes: HashMap<[i64; 3], Outcome> = HashMap::new();
    let (mut min_m, mut max_m) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    let (mut full, mut feasible, mut best) = (0usize, 0usize, (f64::INFINITY, [0.0; 3]));
    for row in reader.records() {
        let row = row?;
        let p = [cx, cy, cz].map(|c| row[c].parse::<f64>().unwrap_or(f64::NAN));
        for a in 0..3 {
            min_m[a] = min_m[a].min(p[a]);
            max_m[a] = max_m[a].max(p[a]);
        }
        let outcome = if &row[status] == "feasible" {
            let energy_j: f64 = row[energy].parse()?;
            feasible += 1;
            if energy_j < best.0 {
                best = (energy_j, p);
            }
            Outcome::Feasible {
                energy_j,
                cycle_time_s: None,
            }
        } else {
            // The detail reads "<stage> check: <reason>".
            let stage = row[detail].split(' ').next().unwrap_or("").to_owned();
            Outcome::Infeasible {
                stage,
                code: row[status].to_owned(),
                detail: String::new(),
            }
        };
        if past_quick_check(&outcome) {
            full += 1;
        }
        if outcomes.insert(key(p), outcome).is_some() {
            return Err(format!("{csv_path}: two rows at {p:?} (several speeds or yaws?)").into());
        }
    }
    println!(
        "exhaustive: {} points, {full} full simulations, {feasible} feasible, best {:.3} J at {:?}",
        outcomes.len(),
        best.0,
        best.1
    );
    // The scan's box, from its summary.json beside the placements (the rows' extent is smaller
    // where the capsule pre-filter wrote no row, and would shift refine's coarse lattice).
    let summary_path = std::path::Path::new(csv_path).with_file_name("summary.json");
    if let Ok(text) = std::fs::read_to_string(&summary_path) {
        let summary: serde_json::Value = serde_json::from_str(&text)?;
        let corner = |name: &str| -> Option<[f64; 3]> {
            let v = summary["settings"]["bounds_m"][name].as_array()?;
            Some([v.first()?.as_f64()?, v.get(1)?.as_f64()?, v.get(2)?.as_f64()?])
        };
        if let (Some(lo), Some(hi)) = (corner("min"), corner("max")) {
            (min_m, max_m) = (lo, hi);
        }
    }
    let space = SearchSpace::new(min_m, max_m, [0.0, 0.0], None)?;
    let mut settings = RefineSettings::new(grid_step_m);
    // Optional: coarse levels and safety factor, to compare rules.
    if let Some(levels) = args.get(3) {
        settings.coarse_levels = levels.parse()?;
    }
    if let Some(factor) = args.get(4) {
        settings.safety_factor = factor.parse()?;
    }
    let mut refine = GridRefine::new(space, settings)?;
    let (mut evaluations, mut refine_full, mut refine_feasible) = (0usize, 0usize, 0usize);
    loop {
        let asked = refine.ask(ps_search::optimizer::ASK_BATCH);
        if asked.is_empty() {
            break;
        }
        let mut told = Vec::with_capacity(asked.len());
        for p in asked {
            // The scan writes no row for a grid point its capsule pre-filter skipped.
            let outcome = outcomes
                .get(&key(p.position_m))
                .cloned()
                .unwrap_or(Outcome::Infeasible {
                    stage: "capsule".into(),
                    code: "no_row".into(),
                    detail: String::new(),
                });
            evaluations += 1;
            refine_full += usize::from(past_quick_check(&outcome));
            refine_feasible += usize::from(outcome.is_feasible());
            told.push((p, outcome));
        }
        refine.tell(&told);
    }
    let (best_point, best_j) = refine
        .ranked()
        .first()
        .map_or(([f64::NAN; 3], f64::NAN), |b| (b.0.position_m, b.1));
    println!(
        "refine: {evaluations} evaluations, {refine_full} full simulations ({:.2}x fewer), {refine_feasible} feasible, best {best_j:.3} J at {best_point:?} ({:+.4} % of the exhaustive best)",
        full as f64 / refine_full as f64,
        (best_j / best.0 - 1.0) * 100.0
    );
    println!("{}", serde_json::to_string_pretty(&refine.report().levels)?);
    // Every pruned region against the scan: was its bound below the least energy in it? For a
    // model's bound, the safety factor it needed: (bound + margin - least) / residual.
    let grid = *refine.grid();
    let [nx, ny, _] = grid.counts;
    let energy_at = |i: [usize; 3]| -> Option<f64> {
        let p = grid.point((i[0] + nx * (i[1] + ny * i[2])) as u64);
        outcomes.get(&key([p.x, p.y, p.z])).and_then(Outcome::energy_j)
    };
    let (mut violated, mut pocket, mut model_regions, mut needed) = (0usize, 0usize, 0usize, Vec::new());
    // The least energy in a region whose bound was wrong (J).
    let mut least_violated_j = f64::INFINITY;
    for r in refine.pruned() {
        let mut least = f64::INFINITY;
        for z in r.lo[2]..=r.hi[2] {
            for y in r.lo[1]..=r.hi[1] {
                for x in r.lo[0]..=r.hi[0] {
                    least = energy_at([x, y, z]).map_or(least, |e| least.min(e));
                }
            }
        }
        if least < r.bound_j {
            violated += 1;
            least_violated_j = least_violated_j.min(least);
            if r.bound_j == f64::INFINITY {
                pocket += 1;
            }
        }
        if let (Some(margin_j), true) = (r.model_margin_j, least.is_finite()) {
            model_regions += 1;
            let residual_j = margin_j / settings.safety_factor;
            needed.push(if residual_j > 0.0 {
                ((r.bound_j + margin_j - least) / residual_j).max(0.0)
            } else {
                0.0
            });
        }
    }
    needed.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        needed
            .get(((needed.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    println!(
        "pruned regions: {}, bound above the least energy in the region: {violated} ({pocket} of them out of reach at every corner yet holding a feasible point; the least energy in any of them {:+.2} % from the best); model-bounded with a feasible point: {model_regions}, safety factor needed: median {:.2}, 99 % {:.2}, 99.9 % {:.2}, max {:.2} (used {}); needing more than 1: {}, 1.5: {}, 2: {}",
        refine.pruned().len(),
        (least_violated_j / best.0 - 1.0) * 100.0,
        quantile(0.5),
        quantile(0.99),
        quantile(0.999),
        quantile(1.0),
        settings.safety_factor,
        needed.iter().filter(|&&s| s > 1.0).count(),
        needed.iter().filter(|&&s| s > 1.5).count(),
        needed.iter().filter(|&&s| s > 2.0).count(),
    );
    Ok(())
}

/// Whether the scan simulated the motion (the outcome is past the capsule and quick checks).
fn past_quick_check(o: &Outcome) -> bool {
    match o {
        Outcome::Feasible { .. } => true,
        Outcome::Infeasible { stage, .. } => !matches!(stage.as_str(), "capsule" | "quick"),
    }
}
