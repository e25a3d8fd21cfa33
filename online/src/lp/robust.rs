//! Robust counterparts of one row a(z) + b(z)ᵀw̃ ≤ c, for all w̃ in a set.
//!
//! # SVC polytope (ARCHITECTURE §5, Shang, Huang & You 2017)
//!
//! For one block D = {w : Σ_i α_i ‖Q(w − u⁽ⁱ⁾)‖₁ ≤ θ} ⊂ R^d, optionally
//! intersected with B = {w : −w ≤ v̂}, the support function is the LP over
//! the lifted polytope (z_i ∈ R^d bounds |Q(w − u⁽ⁱ⁾)| componentwise):
//!
//! ```text
//! σ(b) = max_{w,z} bᵀw  s.t.   Q w − z_i ≤  Q u⁽ⁱ⁾      (λ_i ≥ 0)
//!                             −Q w − z_i ≤ −Q u⁽ⁱ⁾      (μ_i ≥ 0)
//!                             Σ_i α_i 1ᵀ z_i ≤ θ        (η ≥ 0)
//!                             −w ≤ v̂                    (π ≥ 0, only with B)
//! ```
//!
//! Lagrangian stationarity in w: b − Qᵀ Σ_i (λ_i − μ_i) + π = 0; in z_i:
//! λ_i + μ_i − η α_i 1 = 0. The dual objective is the multiplier-weighted
//! right-hand sides, so by LP strong duality (the primal is feasible and
//! bounded whenever D ∩ B is non-empty: D is compact if Q is invertible)
//!
//! ```text
//! σ(b) = min  Σ_i (λ_i − μ_i)ᵀ Q u⁽ⁱ⁾ + η θ + v̂ᵀπ
//!        s.t. Qᵀ Σ_i (λ_i − μ_i) − π = b,  λ_i + μ_i = η α_i 1,  λ, μ, η, π ≥ 0.
//! ```
//!
//! Qᵀ, not Q: the LP works in scaled coordinates where Q̃ = Q S is not
//! symmetric. The row holds for all w ∈ D ∩ B iff a + σ(b) ≤ c, i.e. iff there
//! are multipliers with a + (dual objective) ≤ c: the min disappears because
//! the row only needs *some* feasible dual point. With two blocks (ambient,
//! solar) σ_{D_a × D_s}(b) = σ_{D_a}(b_a) + σ_{D_s}(b_s): one set of
//! multipliers per block per row.
//!
//! **Plain form** ([`svc_plain`]): exactly the above, 2·n_sv·d + 1 (+ d)
//! multipliers per block and row; the equality row j holds the dense
//! Σ_i Σ_l Q_{lj}(λ_il − μ_il).
//!
//! **Substituted form** ([`svc_substituted`], production): λ_i = η α_i 1 − μ_i
//! with 0 ≤ μ_i ≤ η α_i 1 (λ ≥ 0 becomes the upper bound), so
//! λ_i − μ_i = η α_i 1 − 2 μ_i. With ν = Σ_i μ_i ∈ R^d (d extra equalities,
//! so that each equality touches only the μ of one coordinate instead of all
//! n_sv·d):
//!
//! ```text
//! a + η (θ + Σ_i α_i 1ᵀ Q u⁽ⁱ⁾) − 2 Σ_i μ_iᵀ Q u⁽ⁱ⁾ + v̂ᵀπ ≤ c
//! ν = Σ_i μ_i,   (Σ_i α_i) η Qᵀ1 − 2 Qᵀ ν − π = b,   0 ≤ μ_i ≤ η α_i 1,   η, π ≥ 0.
//! ```
//!
//! **Knapsack form** ([`svc_knapsack`]): for fixed (ν, η) the minimisation
//! over μ separates per coordinate l into a continuous knapsack,
//! min −2 Σ_i μ_il c_il s.t. Σ_i μ_il = ν_l, 0 ≤ μ_il ≤ η α_i (c = Q u⁽ⁱ⁾),
//! solved by filling the largest c_il first. With the SVs sorted by c_il
//! descending, A_p and V_p the cumulative α and α·c before the p-th, its value
//! is η·G_l(ν_l/η) with G_l convex piecewise linear, and the perspective of
//! the maximum of G_l's segment lines gives, exactly,
//!
//! ```text
//! e_l ≥ −2 c_(p) ν_l − 2 (V_p − c_(p) A_p) η   for every p,   0 ≤ ν_l ≤ (Σ_i α_i) η,
//! a + η (θ + Σ_i α_i 1ᵀ Q u⁽ⁱ⁾) + Σ_l e_l + v̂ᵀπ ≤ c,
//! ```
//!
//! with the equality rows of the substituted form. The μ disappear: 3d + 1
//! multipliers per block and row instead of n_sv·d, and each piece row has
//! three entries. Only the pieces where ν_l/η lands are ever active, which is
//! what [`crate::step`]'s piece generation exploits: the row then holds a few
//! *slots* whose (ν, η) coefficients are rewritten by `update_A`, and a
//! slot set is exact as soon as no piece of any coordinate is violated.
//!
//! # Budget set (ARCHITECTURE §4.3) with B
//!
//! max bᵀw s.t. Σ_m |w_m|/σ_m ≤ Ω, −w_m ≤ v̂_m (solar m only). Lifting
//! t_m ≥ ±w_m (multipliers λ_m, μ_m), Σ_m t_m/σ_m ≤ Ω (τ), −w ≤ v̂ (π):
//! stationarity gives λ_m − μ_m = b_m + π_m and λ_m + μ_m = τ/σ_m, which for
//! λ, μ ≥ 0 is exactly |b_m + π_m| ≤ τ/σ_m. So
//!
//! ```text
//! σ(b) = min_{τ, π ≥ 0}  Ω τ + v̂ᵀπ   s.t.  τ ≥ ±σ_m (b_m + π_m)  for all m,
//! ```
//!
//! with π_m ≡ 0 for ambient components; components the row does not depend
//! on (b_m ≡ 0) get no rows. Without B this is Ω·max_m σ_m|b_m|,
//! the dual norm of the weighted L1 ball. σ_m = 0 leaves w_m pinned at 0 and
//! its rows read 0 ≤ τ.

use super::sparse::{EntryHandle, LpBuilder, Row};
use crate::sets::{BudgetSet, SvcPolytope};

/// b_m(z) = constant + Σ coef·x_var, one uncertain component's coefficient.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Affine {
    pub constant: f64,
    pub terms: Vec<(usize, f64)>,
}

/// A physical-bound entry of a robust row: its value is v̂_sol,lead / s_lead.
#[derive(Debug, Clone, Copy)]
pub struct ForecastEntry {
    pub handle: EntryHandle,
    pub lead: usize,
}

/// Paper form: λ_i, μ_i, η (and π with B). `b` has length d.
pub fn svc_plain(
    lp: &mut LpBuilder,
    row: Row,
    set: &SvcPolytope,
    b: &[Affine],
    bound: bool,
    forecast: &mut Vec<ForecastEntry>,
) {
    let (d, n_sv) = (set.d, set.n_sv());
    let eta = lp.vars(1);
    let lam = lp.vars(n_sv * d);
    let mu = lp.vars(n_sv * d);
    let pi = bound.then(|| lp.vars(d));
    lp.nonneg(eta);
    for v in 0..n_sv * d {
        lp.nonneg(lam + v);
        lp.nonneg(mu + v);
    }
    for i in 0..n_sv {
        for j in 0..d {
            let r = lp.eq_row(0.0);
            lp.push(r, lam + i * d + j, 1.0);
            lp.push(r, mu + i * d + j, 1.0);
            lp.push(r, eta, -set.alpha[i]);
        }
    }
    for (j, bj) in b.iter().enumerate() {
        let r = lp.eq_row(bj.constant);
        for i in 0..n_sv {
            for l in 0..d {
                let q = set.q_at(l, j);
                lp.push(r, lam + i * d + l, q);
                lp.push(r, mu + i * d + l, -q);
            }
        }
        if let Some(pi) = pi {
            lp.push(r, pi + j, -1.0);
        }
        for &(var, coef) in &bj.terms {
            lp.push(r, var, -coef);
        }
    }
    lp.push(row, eta, set.theta);
    for i in 0..n_sv {
        for l in 0..d {
            let c = set.center(i, l);
            lp.push(row, lam + i * d + l, c);
            lp.push(row, mu + i * d + l, -c);
        }
    }
    bound_multipliers(lp, row, pi, d, forecast);
}

/// Substituted form λ_i = η α_i 1 − μ_i with the aggregate ν = Σ_i μ_i.
pub fn svc_substituted(
    lp: &mut LpBuilder,
    row: Row,
    set: &SvcPolytope,
    b: &[Affine],
    bound: bool,
    forecast: &mut Vec<ForecastEntry>,
) {
    let (d, n_sv) = (set.d, set.n_sv());
    let eta = lp.vars(1);
    let mu = lp.vars(n_sv * d);
    let nu = lp.vars(d);
    let pi = bound.then(|| lp.vars(d));
    lp.nonneg(eta);
    for i in 0..n_sv {
        for j in 0..d {
            lp.nonneg(mu + i * d + j);
            let r = lp.le_row(0.0);
            lp.push(r, mu + i * d + j, 1.0);
            lp.push(r, eta, -set.alpha[i]);
        }
    }
    for j in 0..d {
        let r = lp.eq_row(0.0);
        lp.push(r, nu + j, 1.0);
        for i in 0..n_sv {
            lp.push(r, mu + i * d + j, -1.0);
        }
    }
    aggregate_equalities(lp, set, b, eta, nu, pi);
    lp.push(row, eta, eta_coefficient(set));
    for i in 0..n_sv {
        for l in 0..d {
            lp.push(row, mu + i * d + l, -2.0 * set.center(i, l));
        }
    }
    bound_multipliers(lp, row, pi, d, forecast);
}

/// The pieces of one coordinate's knapsack term (module doc, knapsack form):
/// piece p reads e ≥ `coef[p].0`·ν + `coef[p].1`·η.
#[derive(Debug, Clone, PartialEq)]
pub struct Pieces {
    pub coef: Vec<(f64, f64)>,
}

impl Pieces {
    /// Pieces of coordinate `l` of `set`, in breakpoint order.
    pub fn of(set: &SvcPolytope, l: usize) -> Pieces {
        let mut order: Vec<usize> = (0..set.n_sv()).collect();
        order.sort_by(|&i, &j| set.center(j, l).total_cmp(&set.center(i, l)).then(i.cmp(&j)));
        let (mut mass, mut value) = (0.0, 0.0);
        let mut coef = Vec::with_capacity(order.len());
        let mut last_c = f64::NAN;
        for i in order {
            let c = set.center(i, l);
            // SVs with the same centre give the same line (solar errors at
            // night are exactly 0 for many SVs): keep one.
            if c != last_c {
                coef.push((-2.0 * c, -2.0 * (value - c * mass)));
                last_c = c;
            }
            mass += set.alpha[i];
            value += set.alpha[i] * c;
        }
        Pieces { coef }
    }

    /// All coordinates of a block.
    pub fn all(set: &SvcPolytope) -> Vec<Pieces> {
        (0..set.d).map(|l| Pieces::of(set, l)).collect()
    }

    pub fn value(&self, p: usize, nu: f64, eta: f64) -> f64 {
        let (a, b) = self.coef[p];
        a * nu + b * eta
    }

    /// (piece, value) of the largest piece at (ν, η).
    pub fn argmax(&self, nu: f64, eta: f64) -> (usize, f64) {
        let mut best = (0, f64::NEG_INFINITY);
        for p in 0..self.coef.len() {
            let v = self.value(p, nu, eta);
            if v > best.1 {
                best = (p, v);
            }
        }
        best
    }
}

/// The piece slots of one (robust row, block, coordinate) in the generated form.
#[derive(Debug, Clone)]
pub struct PieceGroup {
    /// Index of this coordinate's [`Pieces`] in the LP's piece list.
    pub piece: usize,
    pub nu: usize,
    pub eta: usize,
    pub e: usize,
    /// (ν entry, η entry) of each slot row.
    pub slots: Vec<(EntryHandle, EntryHandle)>,
}

/// How many pieces [`svc_knapsack`] writes per coordinate.
#[derive(Debug)]
pub enum PieceRows<'a> {
    /// Every piece, static.
    All,
    /// `count` slots per coordinate, recorded in `groups` (values set later);
    /// coordinate l's pieces are entry `first_piece + l` of the LP's piece list.
    Slots {
        count: usize,
        first_piece: usize,
        groups: &'a mut Vec<PieceGroup>,
    },
}

/// Knapsack form: η, ν, e (and π with B) per block and row. `pieces` = [`Pieces::all`].
/// Returns the equality rows, whose right-hand sides are the constants of `b`.
#[allow(clippy::too_many_arguments)]
pub fn svc_knapsack(
    lp: &mut LpBuilder,
    row: Row,
    set: &SvcPolytope,
    pieces: &[Pieces],
    b: &[Affine],
    bound: bool,
    forecast: &mut Vec<ForecastEntry>,
    rows: PieceRows,
) -> Vec<Row> {
    let d = set.d;
    let eta = lp.vars(1);
    let nu = lp.vars(d);
    let e = lp.vars(d);
    let pi = bound.then(|| lp.vars(d));
    lp.nonneg(eta);
    let sum_alpha: f64 = set.alpha.iter().sum();
    for l in 0..d {
        lp.nonneg(nu + l);
        let r = lp.le_row(0.0);
        lp.push(r, nu + l, 1.0);
        lp.push(r, eta, -sum_alpha);
    }
    let eq_rows = aggregate_equalities(lp, set, b, eta, nu, pi);
    match rows {
        PieceRows::All => {
            for (l, pl) in pieces.iter().enumerate() {
                for &(a, c) in &pl.coef {
                    let r = lp.le_row(0.0);
                    lp.push(r, nu + l, a);
                    lp.push(r, eta, c);
                    lp.push(r, e + l, -1.0);
                }
            }
        }
        PieceRows::Slots {
            count,
            first_piece,
            groups,
        } => {
            for l in 0..d {
                let slots = (0..count)
                    .map(|_| {
                        let r = lp.le_row(0.0);
                        let hn = lp.push_tracked(r, nu + l, 0.0);
                        let he = lp.push_tracked(r, eta, 0.0);
                        lp.push(r, e + l, -1.0);
                        (hn, he)
                    })
                    .collect();
                groups.push(PieceGroup {
                    piece: first_piece + l,
                    nu: nu + l,
                    eta,
                    e: e + l,
                    slots,
                });
            }
        }
    }
    lp.push(row, eta, eta_coefficient(set));
    for l in 0..d {
        lp.push(row, e + l, 1.0);
    }
    bound_multipliers(lp, row, pi, d, forecast);
    eq_rows
}

/// The d equality rows of the substituted and knapsack forms,
/// (Σ_i α_i) η Qᵀ1 − 2 Qᵀν − π = b; returns them (rhs = b's constants).
fn aggregate_equalities(
    lp: &mut LpBuilder,
    set: &SvcPolytope,
    b: &[Affine],
    eta: usize,
    nu: usize,
    pi: Option<usize>,
) -> Vec<Row> {
    let d = set.d;
    let sum_alpha: f64 = set.alpha.iter().sum();
    let mut eq_rows = Vec::with_capacity(d);
    for (j, bj) in b.iter().enumerate() {
        let r = lp.eq_row(bj.constant);
        eq_rows.push(r);
        let col_sum: f64 = (0..d).map(|l| set.q_at(l, j)).sum();
        lp.push(r, eta, sum_alpha * col_sum);
        for l in 0..d {
            lp.push(r, nu + l, -2.0 * set.q_at(l, j));
        }
        if let Some(pi) = pi {
            lp.push(r, pi + j, -1.0);
        }
        for &(var, coef) in &bj.terms {
            lp.push(r, var, -coef);
        }
    }
    eq_rows
}

/// η's coefficient in the robust row after the substitution: θ + Σ_i α_i 1ᵀ Q u⁽ⁱ⁾.
fn eta_coefficient(set: &SvcPolytope) -> f64 {
    let centre_sum: f64 = (0..set.n_sv())
        .map(|i| set.alpha[i] * (0..set.d).map(|l| set.center(i, l)).sum::<f64>())
        .sum();
    set.theta + centre_sum
}

/// π ≥ 0 with its tracked coefficient v̂_j in the robust row (physical bound B).
fn bound_multipliers(lp: &mut LpBuilder, row: Row, pi: Option<usize>, d: usize, forecast: &mut Vec<ForecastEntry>) {
    if let Some(pi) = pi {
        for j in 0..d {
            lp.nonneg(pi + j);
            forecast.push(ForecastEntry {
                handle: lp.push_tracked(row, pi + j, 0.0),
                lead: j,
            });
        }
    }
}

/// Budget set over all 2H components; `b` has length 2H (ambient then solar),
/// `bound` adds π for the solar half.
pub fn budget(
    lp: &mut LpBuilder,
    row: Row,
    set: &BudgetSet,
    b: &[Affine],
    bound: bool,
    forecast: &mut Vec<ForecastEntry>,
) {
    let h = b.len() / 2;
    let tau = lp.vars(1);
    let pi = bound.then(|| lp.vars(h));
    lp.nonneg(tau);
    for (m, bm) in b.iter().enumerate() {
        let sigma = set.sigma[m];
        if bm.terms.is_empty() && bm.constant == 0.0 {
            // The row does not depend on w_m: τ ≥ ±σ_m π_m is met by π_m = 0
            // at no cost, so neither row changes the optimum.
            continue;
        }
        for sign in [1.0, -1.0] {
            let r = lp.le_row(-sign * sigma * bm.constant);
            lp.push(r, tau, -1.0);
            for &(var, coef) in &bm.terms {
                lp.push(r, var, sign * sigma * coef);
            }
            if let (Some(pi), true) = (pi, m >= h) {
                lp.push(r, pi + (m - h), sign * sigma);
            }
        }
    }
    lp.push(row, tau, set.omega);
    if let Some(pi) = pi {
        for j in 0..h {
            lp.nonneg(pi + j);
            forecast.push(ForecastEntry {
                handle: lp.push_tracked(row, pi + j, 0.0),
                lead: j,
            });
        }
    }
}

/// Which robust counterpart [`dual_support`] evaluates.
#[derive(Debug, Clone, Copy)]
pub enum DualForm<'a> {
    SvcPlain(&'a SvcPolytope),
    SvcSubstituted(&'a SvcPolytope),
    SvcKnapsack(&'a SvcPolytope),
    Budget(&'a BudgetSet),
}

/// σ(b) as the optimum of the dual written by this module: min y s.t. the
/// robust row −y + (dual objective) ≤ 0, for a constant b. `v_hat` turns on
/// B = {w_sol ≥ −v̂} (for the budget set it covers the solar half). Used to
/// check the dualisation against primal and brute-force support functions.
pub fn dual_support(form: DualForm, b: &[f64], v_hat: Option<&[f64]>) -> Option<f64> {
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};
    let mut lp = LpBuilder::new();
    let y = lp.vars(1);
    lp.set_cost(y, 1.0);
    let row = lp.le_row(0.0);
    lp.push(row, y, -1.0);
    let affine: Vec<Affine> = b
        .iter()
        .map(|&constant| Affine {
            constant,
            terms: Vec::new(),
        })
        .collect();
    let mut forecast = Vec::new();
    let bound = v_hat.is_some();
    match form {
        DualForm::SvcPlain(s) => svc_plain(&mut lp, row, s, &affine, bound, &mut forecast),
        DualForm::SvcSubstituted(s) => svc_substituted(&mut lp, row, s, &affine, bound, &mut forecast),
        DualForm::SvcKnapsack(s) => {
            svc_knapsack(
                &mut lp,
                row,
                s,
                &Pieces::all(s),
                &affine,
                bound,
                &mut forecast,
                PieceRows::All,
            );
        }
        DualForm::Budget(s) => budget(&mut lp, row, s, &affine, bound, &mut forecast),
    }
    let mut problem = lp.finish();
    if let Some(v) = v_hat {
        for f in &forecast {
            let idx = problem.nz_index(f.handle);
            problem.a.nzval[idx] = v[f.lead];
        }
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .expect("valid settings");
    let p = problem.p();
    let mut solver = DefaultSolver::new(&p, &problem.q, &problem.a, &problem.b, &problem.cones, settings).ok()?;
    solver.solve();
    matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    )
    .then(|| solver.solution.x[y])
}
