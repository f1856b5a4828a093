//! How a method name and its settings become an [`Optimizer`]: the one place that builds them,
//! for the CLI's direct search and its replay of an `--ask`/`--tell` state file alike.

use crate::error::SearchError;
use crate::optimizer::Optimizer;
use crate::space::SearchSpace;
use crate::{AnnealSettings, BayesOpt, BayesSettings, RandomSearch, RefineSearch, RefineSettings, SimulatedAnnealing};
use serde::{Deserialize, Serialize};

/// The search methods, all behind [`Optimizer`], by the names the CLI and state files use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Grid refinement down to the exhaustive scan's grid, then a local stage ([`RefineSearch`]).
    Refine,
    /// Bayesian optimisation ([`BayesOpt`]).
    Bo,
    /// Simulated annealing ([`SimulatedAnnealing`]).
    Sa,
    /// Uniform random candidates ([`RandomSearch`]).
    Random,
}

/// What a method may need besides the space: each method reads the settings that concern it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MethodSettings {
    /// Seed of the random choices (bo, sa, random).
    pub seed: u64,
    /// Finest grid spacing of refine (m).
    pub grid_step_m: f64,
    /// Evaluations of refine's local stage (0: none).
    pub local_evaluations: usize,
}

impl Method {
    /// Every method, in the order the CLI lists them.
    pub const ALL: [Method; 4] = [Method::Refine, Method::Bo, Method::Sa, Method::Random];

    /// The name as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            Method::Refine => "refine",
            Method::Bo => "bo",
            Method::Sa => "sa",
            Method::Random => "random",
        }
    }

    /// The method called `name` (as [`Method::name`] spells it).
    pub fn from_name(name: &str) -> Result<Method, SearchError> {
        Method::ALL.into_iter().find(|m| m.name() == name).ok_or_else(|| {
            SearchError::settings(
                "--method",
                format!("unknown method '{name}'"),
                "give refine, bo, sa or random",
            )
        })
    }

    /// Refuses a budget of evaluations the method cannot take (bo: at most
    /// [`crate::bayes::BO_MAX_EVALUATIONS`]).
    pub fn check_budget(self, budget: usize) -> Result<(), SearchError> {
        match self {
            Method::Bo => crate::bayes::check_budget(budget),
            _ => Ok(()),
        }
    }

    /// The optimiser of this method over `space`, with its default settings.
    pub fn optimizer(self, space: SearchSpace, settings: &MethodSettings) -> Result<Box<dyn Optimizer>, SearchError> {
        Ok(match self {
            Method::Refine => Box::new(RefineSearch::new(
                space,
                RefineSettings::new(settings.grid_step_m),
                settings.local_evaluations,
            )?),
            Method::Bo => Box::new(BayesOpt::new(space, settings.seed, BayesSettings::default())?),
            Method::Sa => Box::new(SimulatedAnnealing::new(space, settings.seed, AnnealSettings::default())),
            Method::Random => Box::new(RandomSearch::new(space, settings.seed)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_an_unknown_name_is_refused_with_the_choices() {
        for m in Method::ALL {
            assert_eq!(Method::from_name(m.name()).unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
        }
        let e = Method::from_name("grid").unwrap_err().to_string();
        assert!(e.contains("--method") && e.contains("refine, bo, sa or random"), "{e}");
    }

    #[test]
    fn every_method_builds_an_optimizer_of_its_name_and_bo_refuses_a_large_budget() {
        let space = SearchSpace::new([0.0; 3], [0.5; 3], [0.0, 0.0], None).unwrap();
        let settings = MethodSettings {
            seed: 3,
            grid_step_m: 0.1,
            local_evaluations: 0,
        };
        for m in Method::ALL {
            let mut o = m.optimizer(space, &settings).unwrap();
            assert_eq!(o.name(), m.name());
            assert!(!o.ask(4).is_empty());
        }
        assert!(Method::Bo.check_budget(crate::bayes::BO_MAX_EVALUATIONS + 1).is_err());
        assert!(Method::Sa.check_budget(100_000).is_ok());
        // refine's own settings are checked: a yaw range is refused.
        let yawed = SearchSpace::new([0.0; 3], [0.5; 3], [0.0, 1.0], None).unwrap();
        assert!(Method::Refine.optimizer(yawed, &settings).is_err());
    }
}
