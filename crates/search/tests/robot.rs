//! BO and SA on the bundled robot through the Evaluator (the scan's own pipeline), small budgets:
//! the best they report is the energy the scan gives that placement, it is no better than the
//! exhaustive grid allows, and the whole history is the same for any thread count.

use ps_search::{
    minimise, AnnealSettings, BayesOpt, BayesSettings, Evaluator, Optimizer, Outcome, SearchSpace, SimulatedAnnealing,
};
use std::sync::atomic::AtomicBool;

/// The exhaustive 20 mm scan's best at v1000 in the default box (J), README "Performance" (516.90 J
/// before the jerk sweeps' fix of 2026-12-12).
const EXHAUSTIVE_20MM_BEST_J: f64 = 513.40;
/// A continuous search may beat the 20 mm grid, but not by more than this fraction (the energy
/// changes by well under 1 % within 10 mm of the best grid point).
const BELOW_GRID_AT_MOST: f64 = 0.01;
const BUDGET: usize = 40;

fn evaluator(threads: usize) -> Evaluator {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut scene = ps_scan::SceneConfig::new(repo.join("robots/irb1600/irb1600_10_12.urdf"));
    scene.speeds = vec![ps_motion::path::Speed::Tcp(1.0)];
    Evaluator::load(&scene, &[ps_kinematics::Config::DEFAULT], Some(threads)).unwrap()
}

/// The box around the feasible region of the bench (scripts/bench_search.sh).
fn feasible_box() -> SearchSpace {
    SearchSpace::new([-1.0, -1.2, 0.0], [0.9, 0.8, 0.8], [0.0, 0.0], None).unwrap()
}

/// Makes a fresh optimiser of one method.
type Make<'a> = &'a dyn Fn() -> Box<dyn Optimizer>;

#[test]
fn bo_and_sa_on_the_bundled_robot() {
    let one = evaluator(1);
    let two = evaluator(2);
    let cancel = AtomicBool::new(false);
    let makers: [(&str, Make); 2] = [
        ("bo", &|| {
            Box::new(BayesOpt::new(feasible_box(), 3, BayesSettings::default()).unwrap())
        }),
        ("sa", &|| {
            Box::new(SimulatedAnnealing::new(feasible_box(), 3, AnnealSettings::default()))
        }),
    ];
    for (name, make) in makers {
        let h1 = minimise(make().as_mut(), &one, BUDGET, &|_| {}, &cancel).unwrap();
        let h2 = minimise(make().as_mut(), &two, BUDGET, &|_| {}, &cancel).unwrap();
        assert_eq!(h1, h2, "{name}: the history depends on the thread count");
        assert_eq!(h1.evaluations.len(), BUDGET);
        let best = h1
            .best()
            .unwrap_or_else(|| panic!("{name}: nothing feasible in {BUDGET}"));
        let best_j = best.outcome.energy_j().unwrap();
        eprintln!("{name}: best {best_j:.2} J at {:?}", best.point.position_m);
        assert!(
            best_j >= EXHAUSTIVE_20MM_BEST_J * (1.0 - BELOW_GRID_AT_MOST),
            "{name}: {best_j} J is implausibly far below the exhaustive best"
        );
        // The reported energy is the pipeline's for that placement.
        let again = one.evaluate(&[best.point]).unwrap();
        assert_eq!(again[0].outcome, best.outcome);
        assert!(matches!(again[0].outcome, Outcome::Feasible { .. }));
        assert!(feasible_box().contains(&best.point));
    }
}
