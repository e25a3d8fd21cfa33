//! The primal LPs over the lifted sets, in physical units: min cᵀw over
//! the lifted SVC polytope, the reference every faster method is checked
//! against, and the LP machinery the budget set's LP shares.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::error::WorstCaseError;
use crate::artifact::SvcSet;

/// The settings of every worst-case LP.
pub(super) fn settings() -> DefaultSettings<f64> {
    // No iterative refinement, as for the controller's LP (`step.rs`): the
    // same iterations and answers at about half the time per solve.
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .iterative_refinement_enable(false)
        .max_iter(500)
        .build()
        .expect("valid clarabel settings")
}

/// min cᵀw over a polytope in (w, lifting) variables; w are the first `dim` variables.
pub(super) struct SupportLp {
    what: &'static str,
    dim: usize,
    solver: DefaultSolver<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// Row of −w_j ≤ v̂_j for each bounded coordinate j = first..dim.
    bound_rows: Vec<usize>,
}

impl SupportLp {
    pub(super) fn new(
        what: &'static str,
        dim: usize,
        n_vars: usize,
        triplets: (Vec<usize>, Vec<usize>, Vec<f64>),
        mut b: Vec<f64>,
        bound: Option<usize>,
    ) -> Result<SupportLp, WorstCaseError> {
        let (mut rows, mut cols, mut vals) = triplets;
        let mut bound_rows = Vec::new();
        if let Some(first) = bound {
            for j in first..dim {
                bound_rows.push(b.len());
                rows.push(b.len());
                cols.push(j);
                vals.push(-1.0);
                b.push(0.0);
            }
        }
        let m = b.len();
        let a = CscMatrix::new_from_triplets(m, n_vars, rows, cols, vals);
        let p = CscMatrix::zeros((n_vars, n_vars));
        let q = vec![0.0; n_vars];
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings()).map_err(|e| WorstCaseError::Build {
            what,
            reason: e.to_string(),
        })?;
        Ok(SupportLp {
            what,
            dim,
            solver,
            q,
            b,
            bound_rows,
        })
    }

    /// Sets the bound −w_j ≤ v̂_j for the bounded coordinates.
    pub(super) fn set_bound(&mut self, solar_w_m2: &[f64]) -> Result<(), WorstCaseError> {
        if self.bound_rows.is_empty() {
            return Ok(());
        }
        for (t, &r) in self.bound_rows.iter().enumerate() {
            self.b[r] = solar_w_m2[t].max(0.0);
        }
        self.solver.update_b(&self.b).map_err(|e| WorstCaseError::Build {
            what: self.what,
            reason: e.to_string(),
        })
    }

    /// min cᵀw; an all-zero c gives 0 without a solve.
    pub(super) fn min(&mut self, c: &[f64]) -> Result<f64, WorstCaseError> {
        if c.iter().all(|&v| v == 0.0) {
            return Ok(0.0);
        }
        self.q[..self.dim].copy_from_slice(c);
        self.solver.update_q(&self.q).map_err(|e| WorstCaseError::Build {
            what: self.what,
            reason: e.to_string(),
        })?;
        self.solver.solve();
        let sol = &self.solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            s => {
                return Err(WorstCaseError::Solve {
                    what: self.what,
                    status: format!("{s:?}"),
                })
            }
        }
        let v: f64 = c.iter().zip(&sol.x).map(|(a, b)| a * b).sum();
        if v.is_finite() {
            Ok(v)
        } else {
            Err(WorstCaseError::Solve {
                what: self.what,
                status: "non-finite solution".into(),
            })
        }
    }
}

/// Lifted SVC polytope: variables (w ∈ R^d, z ∈ R^{n_sv·d}).
pub(super) fn svc_lp(what: &'static str, set: &SvcSet, bound: bool) -> Result<SupportLp, WorstCaseError> {
    let d = set.dim();
    let n_sv = set.support_vectors.len();
    let (mut rows, mut cols, mut vals, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (i, sv) in set.support_vectors.iter().enumerate() {
        for r in 0..d {
            let qu: f64 = (0..d).map(|c| set.q[r][c] * sv[c]).sum();
            for sign in [1.0, -1.0] {
                let row = b.len();
                for c in 0..d {
                    rows.push(row);
                    cols.push(c);
                    vals.push(sign * set.q[r][c]);
                }
                rows.push(row);
                cols.push(d + i * d + r);
                vals.push(-1.0);
                b.push(sign * qu);
            }
        }
    }
    let row = b.len();
    for i in 0..n_sv {
        for r in 0..d {
            rows.push(row);
            cols.push(d + i * d + r);
            vals.push(set.alpha[i]);
        }
    }
    b.push(set.theta);
    SupportLp::new(what, d, d + n_sv * d, (rows, cols, vals), b, bound.then_some(0))
}

/// max cᵀw over {w : f(w) ≤ θ} ∩ {w ≥ lower} (primal LP; `lower` = −v̂ for B).
/// A one-off helper for checks: it builds its LP on every call.
pub fn svc_support(set: &SvcSet, c: &[f64], lower: Option<&[f64]>) -> Result<f64, WorstCaseError> {
    let mut lp = svc_lp("svc support", set, lower.is_some())?;
    if let Some(lower) = lower {
        let v: Vec<f64> = lower.iter().map(|l| -l).collect();
        set_bound_exact(&mut lp, &v)?;
    }
    let neg: Vec<f64> = c.iter().map(|v| -v).collect();
    Ok(-lp.min(&neg)?)
}

/// Bound rows −w_j ≤ v_j without clipping v at 0 (general lower bounds).
pub(super) fn set_bound_exact(lp: &mut SupportLp, v: &[f64]) -> Result<(), WorstCaseError> {
    for (t, &r) in lp.bound_rows.iter().enumerate() {
        lp.b[r] = v[t];
    }
    lp.solver.update_b(&lp.b).map_err(|e| WorstCaseError::Build {
        what: lp.what,
        reason: e.to_string(),
    })
}
