//! The search for the lowest-energy placement with fewer full simulations than the exhaustive
//! grid of [`ps_scan`].
//!
//! Every method is an [`Optimizer`] behind one interface: it is *asked* for candidates (a
//! [`Point`]: work-object origin in the robot's base frame, yaw, and programmed speed when the
//! speed is searched too) and *told* their [`Outcome`] (the energy and cycle time, or why the
//! candidate is infeasible). The same interface serves the simulator ([`Evaluator`], through
//! [`minimise`]) and a real robot (`search --ask` / `--tell`: the user measures the energy).
//!
//! A search over a 60 mm box with random candidates:
//!
//! ```
//! use ps_search::{minimise, Evaluator, RandomSearch, SearchSpace};
//! use std::sync::atomic::AtomicBool;
//!
//! let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
//! let scene = ps_scan::SceneConfig::new(repo.join("robots/irb1600/irb1600_10_12.urdf"));
//! let evaluator = Evaluator::load(&scene, &[ps_kinematics::Config::DEFAULT], Some(1))?;
//! let space = SearchSpace::new([0.3, -0.9, 0.3], [0.9, 0.0, 0.6], [0.0, 0.0], None)?;
//! let mut random = RandomSearch::new(space, 7);
//! let history = minimise(&mut random, &evaluator, 8, &|_| {}, &AtomicBool::new(false))?;
//! assert_eq!(history.evaluations.len(), 8);
//! if let Some(best) = history.best() {
//!     println!("best {:.1} J at {:?}", best.outcome.energy_j().unwrap(), best.point.position_m);
//! }
//! # Ok::<(), ps_search::SearchError>(())
//! ```

pub mod anneal;
pub mod bayes;
pub mod error;
pub mod evaluator;
pub mod history;
pub mod html;
pub mod local;
pub mod method;
pub mod online;
pub mod optimizer;
pub mod output;
pub mod pareto;
pub mod random;
pub mod refine;
pub mod space;

pub use anneal::{AnnealSettings, SimulatedAnnealing};
pub use bayes::{BayesOpt, BayesSettings, InfeasibleRule};
pub use error::SearchError;
pub use evaluator::Evaluator;
pub use history::{Evaluation, SearchHistory};
pub use method::{Method, MethodSettings};
pub use online::{Asked, Measured, OnlineSearch, SearchState, StateSettings};
pub use optimizer::{minimise, Optimizer, Outcome};
pub use output::{SearchReport, SearchSettings};
pub use pareto::{pareto_front, ParetoPoint};
pub use random::RandomSearch;
pub use refine::{RefineSearch, RefineSettings};
pub use space::{Point, SearchSpace};
