//! `refine` against the exhaustive scan of the same grid, the whole default box at 40 mm, v1000:
//! the same best placement (or one within 0.1 % of its energy) with several times fewer full
//! simulations, and the local stage's gain. (The 20 mm case of the issue is in the README's
//! Search section, measured with `refine_replay` and the CLI.)

use ps_search::{minimise, Evaluator, RefineSearch, RefineSettings, SearchSpace};
use std::sync::atomic::AtomicBool;

/// The grid of the comparison (m): the default box at 40 mm costs about 8 s of CPU to scan.
const GRID_STEP_M: f64 = 0.04;
/// The full-simulation ratio asserted: measured 10,047 / 1,935 = 5.2 at 40 mm (`refine_replay`;
/// the coarser the grid, the less there is to prune: 13.7x at 20 mm, 4.2x at 60 mm).
const MIN_RATIO: f64 = 4.5;
/// refine's answer may be this fraction above the exhaustive best (the acceptance).
const RELATIVE_TOLERANCE: f64 = 1e-3;

#[test]
fn refine_finds_the_exhaustive_best_of_the_same_grid_with_fewer_full_simulations() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut config = ps_scan::ScanConfig::new(repo.join("robots/irb1600/irb1600_10_12.urdf"));
    config.scene.speeds = vec![ps_motion::path::Speed::Tcp(1.0)];
    config.grid_step_m = GRID_STEP_M;
    let job = ps_scan::ScanJob::load(&config).unwrap();
    let report = ps_scan::run(&job, &mut ps_scan::DiscardRows, &|_| {}, &AtomicBool::new(false)).unwrap();
    let best = report.per_speed[0].best.as_ref().expect("a feasible placement");
    let exhaustive_full = report.counts.full.entered;

    let evaluator = Evaluator::load(&config.scene, &[ps_kinematics::Config::DEFAULT], None).unwrap();
    // The scan's default box (the same lattice: points at whole multiples of the step).
    let (min_m, max_m) = ps_scan::job::default_bounds(&evaluator.scene, &[0.0]).unwrap();
    let space = SearchSpace::new(min_m.into(), max_m.into(), [0.0, 0.0], None).unwrap();
    let mut refine = RefineSearch::new(space, RefineSettings::new(GRID_STEP_M), 30).unwrap();
    let history = minimise(&mut refine, &evaluator, usize::MAX, &|_| {}, &AtomicBool::new(false)).unwrap();
    let r = refine.report();
    let grid_best = r.grid_best_j.unwrap();
    let full = history.evaluations[..r.grid_evaluations]
        .iter()
        .filter(|e| e.fully_simulated)
        .count() as u64;
    eprintln!(
        "40 mm default box: exhaustive best {:.3} J at {:?}, {} full simulations ({} feasible); refine best {grid_best:.3} J, {full} full simulations, {} evaluations; local {:?}",
        best.energy_j,
        best.at,
        exhaustive_full,
        report.counts.simulated,
        r.grid_evaluations,
        r.local
    );
    assert!(history.finished);
    assert_eq!(r.grid.grid_points, job.grid.len(), "refine's lattice is the scan's");
    assert!(
        grid_best <= best.energy_j * (1.0 + RELATIVE_TOLERANCE) && grid_best >= best.energy_j - 1e-9,
        "refine {grid_best} J, exhaustive {} J",
        best.energy_j
    );
    assert!(
        exhaustive_full as f64 >= MIN_RATIO * full as f64,
        "{exhaustive_full} exhaustive vs {full} refine"
    );
    // The per-level counts add up to the lattice stage's full simulations.
    assert_eq!(
        r.grid.levels.iter().map(|l| l.full_simulations as u64).sum::<u64>(),
        full
    );
    // The local stage: in the box, never worse than the grid.
    let local = r.local.unwrap();
    assert!(local.gain_j.unwrap() >= 0.0);
    assert_eq!(local.start_best_j, Some(grid_best));
    assert_eq!(history.evaluations.len(), r.grid_evaluations + local.evaluations);
    assert!(history.evaluations.iter().all(|e| space.contains(&e.point)));
    let overall = history.best().unwrap().outcome.energy_j().unwrap();
    assert_eq!(local.best_j, Some(overall));
}
