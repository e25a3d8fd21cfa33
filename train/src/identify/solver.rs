//! The optimiser of [`super::identify`]: argmin's trust region (Steihaug)
//! on the Gauss–Newton Hessian, stopped when the quadratic model promises
//! less than [`super::CONVERGED_REL_DECREASE`] of the cost.

use argmin::core::{IterState, Problem, Solver, TerminationReason, TerminationStatus, KV};
use argmin::solver::trustregion::{Steihaug, TrustRegion};

use super::covariance::psd_inverse;
use super::problem::FitProblem;
use super::CONVERGED_REL_DECREASE;

/// argmin's trust region with a stopping rule on the Gauss–Newton model.
#[derive(Clone)]
pub(super) struct GaussNewtonTrustRegion {
    pub(super) inner: TrustRegion<Steihaug<Vec<f64>, f64>, f64>,
}

pub(super) type FitState = IterState<Vec<f64>, Vec<f64>, (), Vec<Vec<f64>>, (), f64>;

impl<'a> Solver<FitProblem<'a>, FitState> for GaussNewtonTrustRegion {
    fn name(&self) -> &str {
        "trust region (Steihaug) on the Gauss–Newton Hessian"
    }

    fn init(
        &mut self,
        problem: &mut Problem<FitProblem<'a>>,
        state: FitState,
    ) -> Result<(FitState, Option<KV>), argmin::core::Error> {
        self.inner.init(problem, state)
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<FitProblem<'a>>,
        state: FitState,
    ) -> Result<(FitState, Option<KV>), argmin::core::Error> {
        self.inner.next_iter(problem, state)
    }

    fn terminate(&mut self, state: &FitState) -> TerminationStatus {
        let (Some(g), Some(h)) = (state.get_gradient(), state.get_hessian()) else {
            return TerminationStatus::NotTerminated;
        };
        // Predicted decrease of a full Gauss–Newton step: ½ gᵀ H⁺ g.
        let hinv = psd_inverse(h);
        let mut dec = 0.0;
        for (a, ga) in g.iter().enumerate() {
            for (b, gb) in g.iter().enumerate() {
                if hinv[a][b].is_finite() {
                    dec += 0.5 * ga * hinv[a][b] * gb;
                }
            }
        }
        if dec <= CONVERGED_REL_DECREASE * state.get_cost().max(f64::MIN_POSITIVE) {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}
