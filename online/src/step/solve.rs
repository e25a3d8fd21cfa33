//! Solving: one MPC LP with its clarabel solver, the hour's data loaded
//! into it, and piece generation falling back to the all-pieces LP.

use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};

use super::io::{StepError, SOLVE_TIME_LIMIT_S};
use crate::lp::generation::{Outcome, Slots};
use crate::lp::MpcLp;
use crate::policy::Policy;
use crate::sets::WScale;

/// The settings of every LP a controller solves.
fn solver_settings() -> DefaultSettings<f64> {
    // Data updates need the problem as given: no presolve, explicit zeros kept.
    // Iterative refinement of the KKT solves off: on these LPs it took 45 %
    // of every solve (NYC season: 17.1 → 9.2 ms per DDRMPC step, RMPC
    // 0.55 → 0.34 ms) for the same iteration counts and the same decisions.
    // Convergence is judged on the true residuals of each iterate either
    // way; the tests hold every formulation to the plain LP's optimum (1e-6
    // relative) and every plan to the independent worst case (1e-6 K).
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .iterative_refinement_enable(false)
        .max_iter(200)
        .time_limit(SOLVE_TIME_LIMIT_S)
        .build()
        .expect("valid clarabel settings")
}

/// One LP with its solver and preallocated update buffers.
pub(super) struct SolvedLp {
    pub(super) lp: MpcLp,
    solver: DefaultSolver<f64>,
    b: Vec<f64>,
    forecast_values: Vec<f64>,
    /// [`Formulation::Generated`]: the piece slots, kept from one step to the next.
    pub(super) slots: Slots,
    /// [`Formulation::Generated`]: the same LP with every piece, used when
    /// generation is incomplete (same variable layout).
    pub(super) full: Option<Box<SolvedLp>>,
    /// Whether the last solution came from `full`.
    pub(super) used_full: bool,
}

/// What one solve left behind.
pub(super) struct SolveResult {
    pub(super) ok: bool,
    pub(super) iterations: u32,
    pub(super) objective: f64,
}

impl SolvedLp {
    pub(super) fn new(what: &'static str, mut lp: MpcLp) -> Result<SolvedLp, StepError> {
        let groups = std::mem::take(&mut lp.groups);
        let pieces = std::mem::take(&mut lp.pieces);
        let slots = Slots::new(groups, pieces, &mut lp.problem.a.nzval);
        let p = lp.problem.p();
        let solver = DefaultSolver::new(
            &p,
            &lp.problem.q,
            &lp.problem.a,
            &lp.problem.b,
            &lp.problem.cones,
            solver_settings(),
        )
        .map_err(|e| StepError::Solver {
            what,
            reason: e.to_string(),
        })?;
        let b = lp.problem.b.clone();
        let forecast_values = vec![0.0; lp.forecast_nz.len()];
        Ok(SolvedLp {
            lp,
            solver,
            b,
            forecast_values,
            slots,
            full: None,
            used_full: false,
        })
    }

    /// This step's free response of the limited state, here and in `full`.
    pub(super) fn set_limit_free(&mut self, free_c: &[f64]) {
        self.lp.set_limit_free(free_c);
        if let Some(full) = self.full.as_mut() {
            full.set_limit_free(free_c);
        }
    }

    /// Load this step's data into the solver.
    fn load(&mut self, free_air_c: &[f64], floors_c: &[f64], solar_w_m2: &[f64]) -> bool {
        self.lp.fill_b(free_air_c, floors_c, &mut self.b);
        let mut ok = self.solver.update_b(&self.b).is_ok();
        if !self.forecast_values.is_empty() {
            self.lp.fill_forecast(solar_w_m2, &mut self.forecast_values);
            let update = std::iter::zip(self.lp.forecast_nz.iter(), self.forecast_values.iter());
            ok &= self.solver.update_A(&update).is_ok();
        }
        ok
    }

    fn result(&self, ok: bool, iterations: u32) -> SolveResult {
        let sol = &self.solver.solution;
        let solved = matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved);
        SolveResult {
            ok: ok && solved && sol.x.iter().all(|v| v.is_finite()),
            iterations,
            objective: sol.obj_val,
        }
    }

    pub(super) fn solve(&mut self, free_air_c: &[f64], floors_c: &[f64], solar_w_m2: &[f64]) -> SolveResult {
        self.used_full = false;
        if !self.load(free_air_c, floors_c, solar_w_m2) {
            return SolveResult {
                ok: false,
                iterations: 0,
                objective: f64::NAN,
            };
        }
        if self.slots.is_empty() {
            self.solver.solve();
            return self.result(true, self.solver.solution.iterations);
        }
        let outcome = self.slots.solve(&mut self.solver);
        let iterations = self.slots.iterations;
        if outcome == Outcome::Exact {
            return self.result(true, iterations);
        }
        match self.full.as_deref_mut() {
            Some(full) => {
                let res = full.solve(free_air_c, floors_c, solar_w_m2);
                self.used_full = true;
                SolveResult {
                    iterations: iterations + res.iterations,
                    ..res
                }
            }
            None => self.result(false, iterations),
        }
    }

    /// This step's solar scale, for this LP and its all-pieces twin.
    pub(super) fn set_solar_scale(&mut self, s: &[f64]) {
        self.lp.set_solar_scale(s);
        if let Some(full) = self.full.as_deref_mut() {
            full.set_solar_scale(s);
        }
    }

    pub(super) fn x(&self) -> &[f64] {
        match (&self.full, self.used_full) {
            (Some(full), true) => full.x(),
            _ => &self.solver.solution.x,
        }
    }

    /// The plan's h [W] of the last solution, j = 0..h−1.
    pub(super) fn h_w(&self, h: usize) -> Vec<f64> {
        let (layout, x) = (self.lp.layout, self.x());
        (0..h).map(|j| x[layout.h(j)] * 1e3).collect()
    }

    /// The last solution's policy in physical units (h [W], M [W per unit
    /// of w], `scale` the LP's w scale) and its largest slack [K].
    pub(super) fn policy(&self, h: usize, scale: &WScale) -> (Policy, f64) {
        let (layout, x) = (self.lp.layout, self.x());
        let h_w = self.h_w(h);
        let mut m = vec![vec![0.0; 2 * h]; h];
        for (j, row) in m.iter_mut().enumerate().skip(1) {
            for i in 0..j {
                for c in 0..2 {
                    if let Some(var) = layout.m(j, i, c) {
                        row[2 * i + c] = x[var] * 1e3 / scale.s[c * h + i];
                    }
                }
            }
        }
        let slack = (1..=h).map(|k| x[layout.s(k)].max(0.0)).fold(0.0, f64::max);
        (Policy { h_w, m }, slack)
    }
}
