//! Worst case of a solved policy over the mode's set, computed independently
//! of the MPC LP: the policy (h, M) is propagated through the model as an
//! affine function of w, and each constrained quantity e₀ + eᵀw is minimised
//! over the set by its own *primal* LP on clarabel, in physical units:
//!
//! - SVC block: min eᵀw over the lifted polytope
//!   {(w, z) : z_i ≥ ±Q(w − u⁽ⁱ⁾), Σ_i α_i 1ᵀz_i ≤ θ} (∩ B for solar);
//!   the product D_amb × D_sol splits the minimum into one LP per block;
//! - budget: min eᵀw over {(w, t) : t ≥ ±w, Σ_m t_m/σ_m ≤ Ω} ∩ B;
//! - nominal (CEMPC): the set {0}, so the minimum is e₀.
//!
//! B = {w_sol,k ≥ −v̂_sol,k} (ARCHITECTURE §4.4) when physical bounds are on.
//! This is the test oracle for the dualised rows in [`crate::lp::robust`].
//!
//! [`Method::Knapsack`] (the controller's default) takes the same minima as
//! −σ(−e) through the knapsack dual of [`crate::lp::robust::svc_knapsack`]
//! with piece generation ([`crate::lp::generation`]): a 16-variable LP per
//! block instead of the 255-variable lifted one, still a separate
//! optimisation per quantity over the set, not read off the MPC LP. When
//! generation is incomplete the primal LP decides. Tests check both methods
//! against each other and the primal against brute force.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::artifact::SvcSet;
use crate::lp::generation::{Outcome, Slots};
use crate::lp::robust::{svc_knapsack, Affine, PieceRows, Pieces};
use crate::lp::sparse::LpBuilder;
use crate::lp::{resolve_groups, GENERATED_SLOTS};
use crate::model::{DiscreteModel, AIR, V_AMBIENT, V_GROUND, V_SOLAR, W_AMBIENT, W_SOLAR};
use crate::policy::Policy;
use crate::sets::SvcPolytope;

/// The set a worst case is taken over, in physical units.
#[derive(Debug, Clone, Copy)]
pub enum OracleSet<'a> {
    Nominal,
    Svc {
        ambient: &'a SvcSet,
        solar: &'a SvcSet,
    },
    /// Lead-aware: a quantity that depends on the first k leads is minimised
    /// over the sets of the first k leads (`SvcSet::prefixes`).
    SvcLead {
        ambient: &'a SvcSet,
        solar: &'a SvcSet,
    },
    /// σ has length 2H (ambient leads, then solar leads).
    Budget {
        sigma: &'a [f64],
        omega: f64,
    },
}

#[derive(Debug, thiserror::Error)]
pub enum WorstCaseError {
    #[error("worst-case LP ({what}) could not be built: {reason}")]
    Build { what: &'static str, reason: String },
    #[error("worst-case LP ({what}) ended with status {status}")]
    Solve { what: &'static str, status: String },
}

/// Minimum and maximum of each constrained quantity over the set.
#[derive(Debug, Clone, PartialEq)]
pub struct WorstCaseReport {
    /// min over the set of air at k = 1..H [°C].
    pub air_min_c: Vec<f64>,
    /// min / max over the set of u_j, j = 0..H−1 [W].
    pub u_min_w: Vec<f64>,
    pub u_max_w: Vec<f64>,
}

fn settings() -> DefaultSettings<f64> {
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
struct SupportLp {
    what: &'static str,
    dim: usize,
    solver: DefaultSolver<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// Row of −w_j ≤ v̂_j for each bounded coordinate j = first..dim.
    bound_rows: Vec<usize>,
}

impl SupportLp {
    fn new(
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
    fn set_bound(&mut self, solar_w_m2: &[f64]) -> Result<(), WorstCaseError> {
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
    fn min(&mut self, c: &[f64]) -> Result<f64, WorstCaseError> {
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
fn svc_lp(what: &'static str, set: &SvcSet, bound: bool) -> Result<SupportLp, WorstCaseError> {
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

/// Lifted budget set: variables (w ∈ R^{2H}, t ∈ R^{2H}).
#[allow(clippy::needless_range_loop)] // m indexes w, t and σ together
fn budget_lp(sigma: &[f64], omega: f64, bound: bool) -> Result<SupportLp, WorstCaseError> {
    let dim = sigma.len();
    let h = dim / 2;
    let (mut rows, mut cols, mut vals, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for m in 0..dim {
        for sign in [1.0, -1.0] {
            let row = b.len();
            rows.extend([row, row]);
            cols.extend([m, dim + m]);
            vals.extend([sign, -1.0]);
            b.push(0.0);
        }
        if sigma[m] <= 0.0 {
            // σ_m = 0 pins w_m = 0: t_m ≤ 0.
            rows.push(b.len());
            cols.push(dim + m);
            vals.push(1.0);
            b.push(0.0);
        }
    }
    let row = b.len();
    for (m, &s) in sigma.iter().enumerate() {
        if s > 0.0 {
            rows.push(row);
            cols.push(dim + m);
            vals.push(1.0 / s);
        }
    }
    b.push(omega);
    SupportLp::new("budget", dim, 2 * dim, (rows, cols, vals), b, bound.then_some(h))
}

/// How [`WorstCase`] takes the SVC minima.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Primal LP over the lifted polytope.
    Primal,
    /// Knapsack dual with piece generation; primal LP when generation is incomplete.
    Knapsack,
}

/// σ(c) = min y s.t. y ≥ the knapsack dual objective, in physical units.
struct KnapsackSupport {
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
    fn new(what: &'static str, set: &SvcSet, bound: bool) -> Result<KnapsackSupport, WorstCaseError> {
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

    fn set_bound(&mut self, solar_w_m2: &[f64]) -> Result<(), WorstCaseError> {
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
    fn min(&mut self, c: &[f64]) -> Result<f64, WorstCaseError> {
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

/// One SVC block's evaluator.
/// max gᵀw over an SVC polytope without the physical bound, in closed form.
/// With v = Qw the set reads Σ_l F_l(v_l) ≤ θ, F_l(t) = Σ_i α_i |t − (Qu⁽ⁱ⁾)_l|
/// convex piecewise linear, and the objective is g̃ᵀv with g̃ = Q⁻ᵀg: a
/// separable resource allocation. Every v_l starts at a minimiser of F_l
/// (a weighted median), which spends Σ_l F_l(m_l) of θ; the rest buys, in
/// order of gain per unit of budget |g̃_l| / |F_l'|, the segments between
/// breakpoints outward in the direction of g̃_l's sign (within a coordinate
/// the slopes grow outward, so the global order respects each coordinate's),
/// the last one unbounded with slope Σα. Exact, O(d·n log(d·n)), no LP.
struct SeparableSupport {
    d: usize,
    /// Q⁻¹ row-major (g̃_l = Σ_j Q⁻¹_{jl} g_j).
    q_inv: Vec<f64>,
    /// Per coordinate: centres ascending with their α.
    sorted: Vec<Vec<(f64, f64)>>,
    /// Per coordinate: index of the weighted median in `sorted`.
    median: Vec<usize>,
    /// Per coordinate: α mass strictly left of the median in `sorted`.
    left_of_median: Vec<f64>,
    /// θ − Σ_l F_l(m_l) (≥ 0: the set is not empty).
    budget: f64,
    sum_alpha: f64,
    g_tilde: Vec<f64>,
    /// (gain per unit budget, length, slope, |g̃|) of the candidate segments.
    segments: Vec<(f64, f64, f64, f64)>,
}

impl SeparableSupport {
    /// `None` when Q is singular or the set is empty (the caller keeps the LP).
    fn new(poly: &SvcPolytope) -> Option<SeparableSupport> {
        let d = poly.d;
        let q_inv = invert(&poly.q, d)?;
        let sum_alpha: f64 = poly.alpha.iter().sum();
        if sum_alpha.is_nan() || sum_alpha <= 0.0 {
            return None;
        }
        let mut sorted = Vec::with_capacity(d);
        let mut median = Vec::with_capacity(d);
        let mut left_of_median = Vec::with_capacity(d);
        let mut base = 0.0;
        for l in 0..d {
            let mut c: Vec<(f64, f64)> = (0..poly.n_sv()).map(|i| (poly.center(i, l), poly.alpha[i])).collect();
            c.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut cum = 0.0;
            let mut k_med = c.len() - 1;
            for (k, &(_, a)) in c.iter().enumerate() {
                cum += a;
                if 2.0 * cum >= sum_alpha {
                    k_med = k;
                    break;
                }
            }
            let m = c[k_med].0;
            base += c.iter().map(|&(x, a)| a * (m - x).abs()).sum::<f64>();
            left_of_median.push(c[..k_med].iter().map(|p| p.1).sum());
            sorted.push(c);
            median.push(k_med);
        }
        let budget = poly.theta - base;
        if budget.is_nan() || budget < 0.0 {
            return None;
        }
        let n = poly.n_sv();
        Some(SeparableSupport {
            d,
            q_inv,
            sorted,
            median,
            left_of_median,
            budget,
            sum_alpha,
            g_tilde: vec![0.0; d],
            segments: Vec::with_capacity(d * (n + 1)),
        })
    }

    /// max over the set of gᵀw with g = sign·c.
    fn support(&mut self, c: &[f64], sign: f64) -> f64 {
        let d = self.d;
        for l in 0..d {
            self.g_tilde[l] = sign * (0..d).map(|j| self.q_inv[j * d + l] * c[j]).sum::<f64>();
        }
        self.segments.clear();
        let (a_tot, mut value, mut free_gain) = (self.sum_alpha, 0.0, 0.0);
        for l in 0..d {
            let (gl, c, km) = (self.g_tilde[l], &self.sorted[l], self.median[l]);
            value += gl * c[km].0;
            if gl == 0.0 {
                continue;
            }
            let abs_g = gl.abs();
            let left_of_median = self.left_of_median[l];
            if gl > 0.0 {
                let mut left = left_of_median + c[km].1;
                for k in km..c.len() - 1 {
                    let slope = 2.0 * left - a_tot;
                    let len = c[k + 1].0 - c[k].0;
                    if slope <= 0.0 {
                        free_gain += abs_g * len;
                    } else if len > 0.0 {
                        self.segments.push((abs_g / slope, len, slope, abs_g));
                    }
                    left += c[k + 1].1;
                }
            } else {
                let mut left = left_of_median;
                for k in (1..=km).rev() {
                    let slope = a_tot - 2.0 * left;
                    let len = c[k].0 - c[k - 1].0;
                    if slope <= 0.0 {
                        free_gain += abs_g * len;
                    } else if len > 0.0 {
                        self.segments.push((abs_g / slope, len, slope, abs_g));
                    }
                    left -= c[k - 1].1;
                }
            }
            self.segments.push((abs_g / a_tot, f64::INFINITY, a_tot, abs_g));
        }
        // Unstable sort: no allocation on the step's path; ties are equal rates.
        self.segments.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
        let mut left = self.budget;
        let mut gain = free_gain;
        for &(_, len, slope, abs_g) in &self.segments {
            if left <= 0.0 {
                break;
            }
            let cost = slope * len;
            if cost <= left {
                gain += abs_g * len;
                left -= cost;
            } else {
                gain += abs_g * left / slope;
                left = 0.0;
            }
        }
        value + gain
    }
}

/// Inverse of a d × d row-major matrix by Gauss–Jordan with partial pivoting;
/// `None` if a pivot is below 1e-12 of the largest entry.
fn invert(m: &[f64], d: usize) -> Option<Vec<f64>> {
    let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let mut a = m.to_vec();
    let mut inv = vec![0.0; d * d];
    for i in 0..d {
        inv[i * d + i] = 1.0;
    }
    for col in 0..d {
        let piv = (col..d).max_by(|&x, &y| a[x * d + col].abs().total_cmp(&a[y * d + col].abs()))?;
        if a[piv * d + col].abs() < 1e-12 * scale {
            return None;
        }
        if piv != col {
            for k in 0..d {
                a.swap(piv * d + k, col * d + k);
                inv.swap(piv * d + k, col * d + k);
            }
        }
        let p = a[col * d + col];
        for k in 0..d {
            a[col * d + k] /= p;
            inv[col * d + k] /= p;
        }
        for r in 0..d {
            if r != col {
                let f = a[r * d + col];
                if f != 0.0 {
                    for k in 0..d {
                        a[r * d + k] -= f * a[col * d + k];
                        inv[r * d + k] -= f * inv[col * d + k];
                    }
                }
            }
        }
    }
    Some(inv)
}

enum SvcOracle {
    Primal(Box<SupportLp>),
    Knapsack(Box<KnapsackSupport>),
    /// [`Method::Knapsack`] for a set without the physical bound.
    Separable(Box<SeparableSupport>),
}

impl SvcOracle {
    fn new(what: &'static str, set: &SvcSet, bound: bool, method: Method) -> Result<SvcOracle, WorstCaseError> {
        Ok(match method {
            Method::Primal => SvcOracle::Primal(Box::new(svc_lp(what, set, bound)?)),
            Method::Knapsack if !bound => {
                let d = set.dim();
                let poly = SvcPolytope::new(what, set, &vec![1.0; d]).map_err(|e| WorstCaseError::Build {
                    what,
                    reason: e.to_string(),
                })?;
                match SeparableSupport::new(&poly) {
                    Some(s) => SvcOracle::Separable(Box::new(s)),
                    None => SvcOracle::Knapsack(Box::new(KnapsackSupport::new(what, set, bound)?)),
                }
            }
            Method::Knapsack => SvcOracle::Knapsack(Box::new(KnapsackSupport::new(what, set, bound)?)),
        })
    }

    fn set_bound(&mut self, solar_w_m2: &[f64]) -> Result<(), WorstCaseError> {
        match self {
            SvcOracle::Primal(lp) => lp.set_bound(solar_w_m2),
            SvcOracle::Knapsack(k) => k.set_bound(solar_w_m2),
            SvcOracle::Separable(_) => Ok(()),
        }
    }

    fn min(&mut self, c: &[f64]) -> Result<f64, WorstCaseError> {
        match self {
            SvcOracle::Primal(lp) => lp.min(c),
            SvcOracle::Knapsack(k) => k.min(c),
            // min cᵀw = −max (−c)ᵀw.
            SvcOracle::Separable(sep) => Ok(-sep.support(c, -1.0)),
        }
    }
}

enum Oracle {
    Nominal,
    Svc {
        ambient: Box<SvcOracle>,
        solar: Box<SvcOracle>,
    },
    /// Entry k−1: the sets of the first k leads.
    SvcLead {
        ambient: Vec<SvcOracle>,
        solar: Vec<SvcOracle>,
    },
    Budget(Box<SupportLp>),
    /// The budget set by the greedy knapsack of [`budget_support_greedy`].
    BudgetGreedy {
        sigma: Vec<f64>,
        omega: f64,
        bound: bool,
        /// −(lower bound) of each coordinate (∞ where unbounded).
        room: Vec<f64>,
        buf: Vec<(f64, f64)>,
    },
}

/// min cᵀw over {Σ_m |w_m|/σ_m ≤ Ω, w_m = 0 where σ_m ≤ 0, w_m ≥ −room_m}
/// (room_m ≥ 0, ∞ for no bound) in closed form: a continuous knapsack.
/// Moving w_m against the sign of c_m lowers the objective by |c_m|σ_m per
/// unit of budget, for at most room_m/σ_m units when that direction is
/// negative; the budget goes to the best rates first. `buf` is scratch.
pub fn budget_support_greedy(sigma: &[f64], omega: f64, c: &[f64], room: &[f64], buf: &mut Vec<(f64, f64)>) -> f64 {
    buf.clear();
    for m in 0..c.len() {
        if sigma[m] <= 0.0 || c[m] == 0.0 {
            continue;
        }
        let capacity = if c[m] > 0.0 { room[m] / sigma[m] } else { f64::INFINITY };
        buf.push((c[m].abs() * sigma[m], capacity));
    }
    buf.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut left, mut value) = (omega, 0.0);
    for &(rate, capacity) in buf.iter() {
        if left <= 0.0 {
            break;
        }
        let used = capacity.min(left);
        value -= rate * used;
        left -= used;
    }
    value
}

/// Worst-case evaluator for one model, horizon and set; LPs built once.
pub struct WorstCase {
    h: usize,
    n: usize,
    model: DiscreteModel,
    ground_c: f64,
    u_max_w: f64,
    oracle: Oracle,
    /// x̄ (n) and the linear part X (n × 2H, row-major) of x_k(w) = x̄ + X w.
    xbar: Vec<f64>,
    xlin: Vec<f64>,
    xbar_next: Vec<f64>,
    xlin_next: Vec<f64>,
    ulin: Vec<f64>,
    coef: Vec<f64>,
    /// g_k of w_sol,k = g_k r_k: the solar set is a set of r (clear-sky
    /// units, [`WorstCase::set_solar_gain`]); 1 otherwise.
    solar_gain: Vec<f64>,
    /// `coef` with its solar part times g.
    coef_r: Vec<f64>,
    /// v̂_sol,k / g_k.
    bound_r: Vec<f64>,
}

impl WorstCase {
    /// With the primal lifted LPs ([`Method::Primal`]).
    pub fn new(
        model: &DiscreteModel,
        horizon: usize,
        ground_c: f64,
        u_max_w: f64,
        set: OracleSet,
        physical_bounds: bool,
    ) -> Result<WorstCase, WorstCaseError> {
        WorstCase::with_method(model, horizon, ground_c, u_max_w, set, physical_bounds, Method::Primal)
    }

    pub fn with_method(
        model: &DiscreteModel,
        horizon: usize,
        ground_c: f64,
        u_max_w: f64,
        set: OracleSet,
        physical_bounds: bool,
        method: Method,
    ) -> Result<WorstCase, WorstCaseError> {
        let oracle = match set {
            OracleSet::Nominal => Oracle::Nominal,
            OracleSet::Svc { ambient, solar } => Oracle::Svc {
                ambient: Box::new(SvcOracle::new("ambient set", ambient, false, method)?),
                solar: Box::new(SvcOracle::new("solar set", solar, physical_bounds, method)?),
            },
            OracleSet::SvcLead { ambient, solar } => {
                let build = |what: &'static str, set: &SvcSet, bound: bool| -> Result<Vec<SvcOracle>, WorstCaseError> {
                    if set.prefixes.len() != horizon {
                        return Err(WorstCaseError::Build {
                            what,
                            reason: format!(
                                "has {} lead-aware prefixes, expected horizon = {horizon}",
                                set.prefixes.len()
                            ),
                        });
                    }
                    (1..=horizon)
                        .map(|k| SvcOracle::new(what, &set.prefix_set(k), bound, method))
                        .collect()
                };
                Oracle::SvcLead {
                    ambient: build("ambient lead-aware sets", ambient, false)?,
                    solar: build("solar lead-aware sets", solar, physical_bounds)?,
                }
            }
            OracleSet::Budget { sigma, omega } if method == Method::Knapsack => Oracle::BudgetGreedy {
                sigma: sigma.to_vec(),
                omega,
                bound: physical_bounds,
                room: vec![f64::INFINITY; sigma.len()],
                buf: Vec::with_capacity(sigma.len()),
            },
            OracleSet::Budget { sigma, omega } => Oracle::Budget(Box::new(budget_lp(sigma, omega, physical_bounds)?)),
        };
        let n = model.n_states();
        let w = 2 * horizon;
        Ok(WorstCase {
            h: horizon,
            n,
            model: model.clone(),
            ground_c,
            u_max_w,
            oracle,
            xbar: vec![0.0; n],
            xlin: vec![0.0; n * w],
            xbar_next: vec![0.0; n],
            xlin_next: vec![0.0; n * w],
            ulin: vec![0.0; w],
            coef: vec![0.0; w],
            solar_gain: vec![1.0; horizon],
            coef_r: vec![0.0; w],
            bound_r: vec![0.0; horizon],
        })
    }

    /// The solar set holds r with w_sol,k = g_k r_k from the next
    /// [`evaluate`](Self::evaluate) on (clear-sky-unit sets: g = n(t)); all
    /// g_k must be positive.
    pub fn set_solar_gain(&mut self, g: &[f64]) {
        self.solar_gain.copy_from_slice(g);
    }

    pub fn u_max_w(&self) -> f64 {
        self.u_max_w
    }

    /// min over the set of e₀ + eᵀw, e = `self.coef`, for a quantity that
    /// depends on the first `leads` leads only.
    fn min_affine(&mut self, e0: f64, leads: usize) -> Result<f64, WorstCaseError> {
        let h = self.h;
        // eᵀw = e_aᵀw_a + (g ⊙ e_s)ᵀ r.
        self.coef_r.copy_from_slice(&self.coef);
        for (c, g) in self.coef_r[h..].iter_mut().zip(&self.solar_gain) {
            *c *= g;
        }
        let coef = &self.coef_r;
        Ok(e0
            + match &mut self.oracle {
                Oracle::Nominal => 0.0,
                Oracle::Svc { ambient, solar } => ambient.min(&coef[..h])? + solar.min(&coef[h..])?,
                Oracle::SvcLead { .. } if leads == 0 => 0.0,
                Oracle::SvcLead { ambient, solar } => {
                    ambient[leads - 1].min(&coef[..leads])? + solar[leads - 1].min(&coef[h..h + leads])?
                }
                Oracle::Budget(lp) => lp.min(coef)?,
                Oracle::BudgetGreedy {
                    sigma,
                    omega,
                    room,
                    buf,
                    ..
                } => budget_support_greedy(sigma, *omega, coef, room, buf),
            })
    }

    /// Evaluate every constrained quantity. With `inputs = false` only the air
    /// temperatures are computed (the others are left at their nominal value).
    pub fn evaluate(
        &mut self,
        x0_c: &[f64],
        forecast_ambient_c: &[f64],
        forecast_solar_w_m2: &[f64],
        policy: &Policy,
        inputs: bool,
        report: &mut WorstCaseReport,
    ) -> Result<(), WorstCaseError> {
        let (h, n, w) = (self.h, self.n, 2 * self.h);
        // −w_sol ≤ v̂ is −r ≤ v̂/g in the set's units.
        for ((b, v), g) in self.bound_r.iter_mut().zip(forecast_solar_w_m2).zip(&self.solar_gain) {
            *b = v / g;
        }
        let bound_r = &self.bound_r;
        match &mut self.oracle {
            Oracle::Nominal => {}
            Oracle::Svc { solar, .. } => solar.set_bound(bound_r)?,
            Oracle::SvcLead { solar, .. } => {
                for (k, o) in solar.iter_mut().enumerate() {
                    o.set_bound(&bound_r[..=k])?;
                }
            }
            Oracle::Budget(lp) => lp.set_bound(bound_r)?,
            Oracle::BudgetGreedy { bound, room, .. } => {
                if *bound {
                    for (r, s) in room[h..].iter_mut().zip(bound_r) {
                        *r = s.max(0.0);
                    }
                }
            }
        }
        report.air_min_c.resize(h, 0.0);
        report.u_min_w.resize(h, 0.0);
        report.u_max_w.resize(h, 0.0);
        self.xbar.copy_from_slice(&x0_c[..n]);
        self.xlin.fill(0.0);
        for k in 0..h {
            self.ulin.fill(0.0);
            for i in 0..k {
                self.ulin[i] = policy.m[k][2 * i];
                self.ulin[h + i] = policy.m[k][2 * i + 1];
            }
            let u_bar = policy.h_w[k];
            if inputs {
                self.coef.copy_from_slice(&self.ulin);
                report.u_min_w[k] = self.min_affine(u_bar, k)?;
                for v in self.coef.iter_mut() {
                    *v = -*v;
                }
                report.u_max_w[k] = -self.min_affine(-u_bar, k)?;
            } else {
                report.u_min_w[k] = u_bar;
                report.u_max_w[k] = u_bar;
            }
            let mut v = [0.0; 3];
            v[V_SOLAR] = forecast_solar_w_m2[k];
            v[V_AMBIENT] = forecast_ambient_c[k];
            v[V_GROUND] = self.ground_c;
            let m = &self.model;
            for r in 0..n {
                let ax: f64 = (0..n).map(|c| m.a[r][c] * self.xbar[c]).sum();
                let bv: f64 = (0..3).map(|c| m.b_v[r][c] * v[c]).sum();
                self.xbar_next[r] = ax + m.b_u[r] * u_bar + bv;
                for col in 0..w {
                    let ax: f64 = (0..n).map(|c| m.a[r][c] * self.xlin[c * w + col]).sum();
                    self.xlin_next[r * w + col] = ax + m.b_u[r] * self.ulin[col];
                }
                self.xlin_next[r * w + k] += m.b_w[r][W_AMBIENT];
                self.xlin_next[r * w + h + k] += m.b_w[r][W_SOLAR];
            }
            std::mem::swap(&mut self.xbar, &mut self.xbar_next);
            std::mem::swap(&mut self.xlin, &mut self.xlin_next);
            self.coef.copy_from_slice(&self.xlin[AIR * w..(AIR + 1) * w]);
            report.air_min_c[k] = self.min_affine(self.xbar[AIR], k + 1)?;
        }
        Ok(())
    }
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

/// max cᵀw over {w : Σ_m |w_m|/σ_m ≤ Ω} ∩ {w_sol ≥ lower} (`c` of length 2H,
/// `lower` of length H for the solar half).
pub fn budget_support(sigma: &[f64], omega: f64, c: &[f64], lower: Option<&[f64]>) -> Result<f64, WorstCaseError> {
    let mut lp = budget_lp(sigma, omega, lower.is_some())?;
    if let Some(lower) = lower {
        let v: Vec<f64> = lower.iter().map(|l| -l).collect();
        set_bound_exact(&mut lp, &v)?;
    }
    let neg: Vec<f64> = c.iter().map(|v| -v).collect();
    Ok(-lp.min(&neg)?)
}

/// Bound rows −w_j ≤ v_j without clipping v at 0 (general lower bounds).
fn set_bound_exact(lp: &mut SupportLp, v: &[f64]) -> Result<(), WorstCaseError> {
    for (t, &r) in lp.bound_rows.iter().enumerate() {
        lp.b[r] = v[t];
    }
    lp.solver.update_b(&lp.b).map_err(|e| WorstCaseError::Build {
        what: lp.what,
        reason: e.to_string(),
    })
}
