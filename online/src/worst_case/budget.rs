//! The RMPC budget set W_Ω = {Σ_m |w_m|/σ_m ≤ Ω} (ARCHITECTURE §4.3): its
//! lifted primal LP and the greedy closed form the controller uses.

use super::error::WorstCaseError;
use super::primal::{set_bound_exact, SupportLp};

/// Lifted budget set: variables (w ∈ R^{2H}, t ∈ R^{2H}).
#[allow(clippy::needless_range_loop)] // m indexes w, t and σ together
pub(super) fn budget_lp(sigma: &[f64], omega: f64, bound: bool) -> Result<SupportLp, WorstCaseError> {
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
