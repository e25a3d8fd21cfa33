//! Sequential minimal optimization for the SVC dual
//! min_α αᵀKα s.t. 0 ≤ α_i ≤ C, Σ_i α_i = 1, with K = c·11ᵀ − D.
//!
//! On the feasible set αᵀKα = c − αᵀDα, so the solver works on the distance
//! matrix D alone and minimises F(α) = −αᵀDα; the WGIK offsets only make K
//! positive definite, which makes F convex on the feasible set.
//!
//! Requirements on the problem: D symmetric, non-negative, zero diagonal and
//! conditionally negative definite (true for any ℓ1 distance matrix: ℓ1 is of
//! negative type), so that F is convex on {Σα = 1}; C ≥ 1/N so that the
//! feasible set is not empty.
//!
//! Method: LIBSVM's one-class scheme with all labels +1. With G = ∇F =
//! −2Dα, I_up = {t : α_t < C}, I_low = {t : α_t > 0}, the KKT conditions are
//! m(α) = max_{I_up} −G_t ≤ M(α) = min_{I_low} −G_t. Each iteration picks
//! i = argmax_{I_up} −G_t (first order) and j by the second-order rule
//! j = argmin { −b_it² / a_it : t ∈ I_low, −G_t < −G_i }, b_it = G_t − G_i,
//! a_it = 4·D_it (the curvature of F along e_i − e_t; τ = 1e-12 if 0, e.g.
//! for duplicate samples), then moves δ = b_ij / a_ij from α_j to α_i, clipped
//! to the box. The solver stops when m − M ≤ `tol`·max(1, max D): the KKT
//! gap in the units of the gradient. At such a point the duality gap of
//! the QP is at most (m − M) (Σα = 1), so the objective αᵀDα is within
//! `tol`·max D of the optimum; [`DEFAULT_TOL`] = 1e-9.
//!
//! ## Reference
//! R.-E. Fan, P.-H. Chen, C.-J. Lin, "Working set selection using second
//! order information for training support vector machines", JMLR 6 (2005)
//! 1889–1918 (Algorithm 1, WSS 1 with the τ rule). C.-C. Chang, C.-J. Lin,
//! "LIBSVM: a library for support vector machines", ACM TIST 2 (2011), §4.1.

// Index loops mirror the matrix formulas (D_ij, Σ_ab) they implement.
#![allow(clippy::needless_range_loop)]

/// Relative KKT-gap tolerance (see the module docs).
pub const DEFAULT_TOL: f64 = 1e-9;
/// Curvature used when a_it ≤ 0 (LIBSVM's τ).
const TAU: f64 = 1e-12;

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoSettings {
    /// Relative KKT-gap tolerance.
    pub tol: f64,
    /// Iteration cap; reaching it is an error, not a silent answer.
    pub max_iter: usize,
}

impl Default for SmoSettings {
    fn default() -> Self {
        SmoSettings {
            tol: DEFAULT_TOL,
            max_iter: 10_000_000,
        }
    }
}

/// The SMO optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoSolution {
    pub alpha: Vec<f64>,
    /// αᵀDα at `alpha`.
    pub objective: f64,
    /// (Dα)_i = f(u⁽ⁱ⁾) at every training sample.
    pub scores: Vec<f64>,
    /// Final KKT gap m − M (absolute, gradient units).
    pub kkt_gap: f64,
    pub iterations: usize,
}

/// SMO did not reach the tolerance within `max_iter` iterations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("SMO stopped after {iterations} iterations with KKT gap {gap:e} above {tol:e}")]
pub struct SmoNotConverged {
    pub iterations: usize,
    pub gap: f64,
    pub tol: f64,
}

/// Maximise αᵀDα over {0 ≤ α ≤ c_box, Σα = 1}; `dist` is row-major N × N.
#[track_caller]
pub fn solve(dist: &[f64], n: usize, c_box: f64, settings: SmoSettings) -> Result<SmoSolution, SmoNotConverged> {
    assert_eq!(dist.len(), n * n, "distance matrix is not N × N");
    assert!(
        n >= 1 && c_box * n as f64 >= 1.0 - 1e-12,
        "infeasible box: C = {c_box}, N = {n}"
    );
    let scale = dist.iter().fold(1.0_f64, |m, &v| m.max(v));
    let tol_abs = settings.tol * scale;
    let mut alpha = feasible_start(n, c_box);
    // s = Dα; G = −2s, so −G = 2s and comparisons can use s directly.
    let mut s = vec![0.0; n];
    for (j, &a) in alpha.iter().enumerate() {
        if a != 0.0 {
            for i in 0..n {
                s[i] += a * dist[i * n + j];
            }
        }
    }
    let mut iterations = 0;
    loop {
        let pair = select_pair(dist, n, c_box, &alpha, &s);
        let gap = pair.g_max - pair.g_min;
        let (Some(i), Some(j)) = (pair.i, pair.j) else {
            return Ok(finish(dist, n, alpha, gap.max(0.0), iterations));
        };
        if gap <= tol_abs {
            return Ok(finish(dist, n, alpha, gap.max(0.0), iterations));
        }
        if iterations >= settings.max_iter {
            return Err(SmoNotConverged {
                iterations,
                gap,
                tol: tol_abs,
            });
        }
        iterations += 1;
        if !move_pair(dist, n, c_box, &mut alpha, &mut s, i, j) {
            // Round-off left nothing to move; the pair is optimal to machine precision.
            return Ok(finish(dist, n, alpha, gap, iterations));
        }
    }
}

/// LIBSVM's one-class start: the first ⌊1/C⌋ at the bound, the remainder
/// on the next; it begins sparse, as the optimum is.
fn feasible_start(n: usize, c_box: f64) -> Vec<f64> {
    let mut alpha = vec![0.0; n];
    let mut left = 1.0;
    for a in alpha.iter_mut() {
        if left <= 0.0 {
            break;
        }
        *a = c_box.min(left);
        left -= *a;
    }
    alpha
}

/// The working set of one iteration and the KKT bounds m = `g_max`,
/// M = `g_min` (in −G = 2s).
struct Pair {
    /// argmax_{I_up} −G_t (first order), `None` when I_up is empty.
    i: Option<usize>,
    /// The second-order choice in I_low, `None` when no t improves on i.
    j: Option<usize>,
    g_max: f64,
    g_min: f64,
}

/// Working set selection (WSS 1 with the τ rule, see the module docs).
fn select_pair(dist: &[f64], n: usize, c_box: f64, alpha: &[f64], s: &[f64]) -> Pair {
    let upper = |a: f64| a < c_box;
    let lower = |a: f64| a > 0.0;
    // −G_t = 2 s_t.
    let mut i_sel = usize::MAX;
    let mut g_max = f64::NEG_INFINITY;
    for t in 0..n {
        if upper(alpha[t]) && 2.0 * s[t] > g_max {
            g_max = 2.0 * s[t];
            i_sel = t;
        }
    }
    let mut g_min = f64::INFINITY;
    let mut j_sel = usize::MAX;
    let mut best = f64::INFINITY;
    for t in 0..n {
        if !lower(alpha[t]) {
            continue;
        }
        let mg = 2.0 * s[t];
        g_min = g_min.min(mg);
        if i_sel != usize::MAX {
            let b = g_max - mg;
            if b > 0.0 {
                let a = 4.0 * dist[i_sel * n + t];
                let a = if a > 0.0 { a } else { TAU };
                let v = -b * b / a;
                if v < best {
                    best = v;
                    j_sel = t;
                }
            }
        }
    }
    Pair {
        i: (i_sel != usize::MAX).then_some(i_sel),
        j: (j_sel != usize::MAX).then_some(j_sel),
        g_max,
        g_min,
    }
}

/// Move δ = b_ij / a_ij, clipped to the box, from α_j to α_i and update
/// s = Dα; false (nothing changed) when round-off leaves δ ≤ 0.
fn move_pair(dist: &[f64], n: usize, c_box: f64, alpha: &mut [f64], s: &mut [f64], i: usize, j: usize) -> bool {
    let a_ij = {
        let a = 4.0 * dist[i * n + j];
        if a > 0.0 {
            a
        } else {
            TAU
        }
    };
    let b_ij = 2.0 * s[i] - 2.0 * s[j];
    let delta = (b_ij / a_ij).min(c_box - alpha[i]).min(alpha[j]);
    if delta <= 0.0 {
        return false;
    }
    alpha[i] += delta;
    alpha[j] -= delta;
    // Snap to the bounds so that the index sets are exact.
    if c_box - alpha[i] <= 1e-15 * c_box {
        alpha[i] = c_box;
    }
    if alpha[j] <= 1e-15 * c_box {
        alpha[j] = 0.0;
    }
    let (row_i, row_j) = (&dist[i * n..(i + 1) * n], &dist[j * n..(j + 1) * n]);
    for t in 0..n {
        s[t] += delta * (row_i[t] - row_j[t]);
    }
    true
}

/// The solution with Dα recomputed from scratch (no drift from the updates).
fn finish(dist: &[f64], n: usize, alpha: Vec<f64>, kkt_gap: f64, iterations: usize) -> SmoSolution {
    let scores: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| dist[i * n + j] * alpha[j]).sum())
        .collect();
    let objective = alpha.iter().zip(&scores).map(|(a, v)| a * v).sum();
    SmoSolution {
        alpha,
        objective,
        scores,
        kkt_gap,
        iterations,
    }
}
