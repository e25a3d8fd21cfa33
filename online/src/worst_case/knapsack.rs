//! min cᵀw over an SVC set with the physical bound, as −σ(−c) through the
//! knapsack dual of [`crate::lp::robust::svc_knapsack`] with piece
//! generation ([`crate::lp::generation`]); the primal LP decides when
//! generation is incomplete.

use clarabel::solver::DefaultSolver;

use super::error::WorstCaseError;
use super::primal::{settings, svc_lp, SupportLp};
use crate::artifact::SvcSet;
use crate::lp::generation::{Outcome, Slots};
use crate::lp::robust::{svc_knapsack, Affine, PieceRows, Pieces};
use crate::lp::sparse::LpBuilder;
use crate::lp::{resolve_groups, GENERATED_SLOTS};
use crate::sets::SvcPolytope;

/// σ(c) = min y s.t. y ≥ the knapsack dual objective, in physical units.
pub(super) struct KnapsackSupport {
    what: &'static str,
    solver: DefaultSolver<f64>,
    slots: Slots,
    b: Vec<f64>,
    /// Index in b of the equality row of each coordinate.
    eq_rows: Vec<usize>,
    /// A.nzval index of the π coefficient of each coordinate (with B).
    forecast_nz: Vec<usize>,
    forecast_values: Vec<f64>,
    y: usize,
    primal: SupportLp,
}

impl KnapsackSupport {
    pub(super) fn new(what: &'static str, set: &SvcSet, bound: bool) -> Result<KnapsackSupport, WorstCaseError> {
        let d = set.dim();
        let build = |reason: String| WorstCaseError::Build { what, reason };
        let poly = SvcPolytope::new(what, set, &vec![1.0; d]).map_err(|e| build(e.to_string()))?;
        let pieces = Pieces::all(&poly);
        let mut lp = LpBuilder::new();
        let y = lp.vars(1);
        lp.set_cost(y, 1.0);
        let row = lp.le_row(0.0);
        lp.push(row, y, -1.0);
        let b = vec![Affine::default(); d];
        let (mut forecast, mut groups) = (Vec::new(), Vec::new());
        let eq = svc_knapsack(
            &mut lp,
            row,
            &poly,
            &pieces,
            &b,
            bound,
            &mut forecast,
            PieceRows::Slots {
                count: GENERATED_SLOTS,
                first_piece: 0,
                groups: &mut groups,
            },
        );
        let mut problem = lp.finish();
        let groups = resolve_groups(&problem, groups);
        let slots = Slots::new(groups, pieces, &mut problem.a.nzval);
        let p = problem.p();
        let solver = DefaultSolver::new(&p, &problem.q, &problem.a, &problem.b, &problem.cones, settings())
            .map_err(|e| build(e.to_string()))?;
        Ok(KnapsackSupport {
            what,
            solver,
            slots,
            eq_rows: eq.iter().map(|&r| problem.row_index(r)).collect(),
            forecast_nz: forecast.iter().map(|f| problem.nz_index(f.handle)).collect(),
            forecast_values: vec![0.0; forecast.len()],
            b: problem.b.clone(),
            y,
            primal: svc_lp(what, set, bound)?,
        })
    }

    pub(super) fn set_bound(&mut self, solar_w_m2: &[f64]) -> Result<(), WorstCaseError> {
        self.primal.set_bound(solar_w_m2)?;
        if self.forecast_nz.is_empty() {
            return Ok(());
        }
        for (v, s) in self.forecast_values.iter_mut().zip(solar_w_m2) {
            *v = s.max(0.0);
        }
        let update = std::iter::zip(self.forecast_nz.iter(), self.forecast_values.iter());
        self.solver.update_A(&update).map_err(|e| WorstCaseError::Build {
            what: self.what,
            reason: e.to_string(),
        })
    }

    /// min cᵀw = −σ(−c).
    pub(super) fn min(&mut self, c: &[f64]) -> Result<f64, WorstCaseError> {
        if c.iter().all(|&v| v == 0.0) {
            return Ok(0.0);
        }
        for (&r, &cj) in self.eq_rows.iter().zip(c) {
            self.b[r] = -cj;
        }
        let loaded = self.solver.update_b(&self.b).is_ok();
        if loaded && self.slots.solve(&mut self.solver) == Outcome::Exact {
            let v = -self.solver.solution.x[self.y];
            if v.is_finite() {
                return Ok(v);
            }
        }
        self.primal.min(c)
    }
}
