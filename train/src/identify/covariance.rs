//! Standard errors of the identified coordinates: the sandwich covariance
//! with Newey–West weights over overlapping windows, and the small dense
//! helpers it needs (Gram matrix, PSD inverse; products are faer's).

use super::*;
use crate::discretize::{to_mat, to_rows};

/// JᵀJ of Jacobian rows.
pub(super) fn gram(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let p = rows.first().map_or(0, Vec::len);
    let mut h = vec![vec![0.0; p]; p];
    for row in rows {
        for a in 0..p {
            for b in 0..p {
                h[a][b] += row[a] * row[b];
            }
        }
    }
    h
}

/// Inverse of a symmetric positive semi-definite matrix through its
/// eigendecomposition; eigenvalues below 1e-12 × the largest are treated as
/// infinite variance (the returned entries along them are infinite).
pub(super) fn psd_inverse(m: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let p = m.len();
    let a = Mat::from_fn(p, p, |i, j| 0.5 * (m[i][j] + m[j][i]));
    let Ok(eig) = a.self_adjoint_eigen(faer::Side::Lower) else {
        return vec![vec![f64::INFINITY; p]; p];
    };
    let s = eig.S();
    let u = eig.U();
    let top = (0..p).map(|i| s[i]).fold(0.0f64, f64::max);
    let mut out = vec![vec![0.0; p]; p];
    for k in 0..p {
        let inv = if s[k] > 1e-12 * top { 1.0 / s[k] } else { f64::INFINITY };
        for i in 0..p {
            for j in 0..p {
                let v = u[(i, k)] * u[(j, k)];
                if v != 0.0 {
                    out[i][j] += v * inv;
                }
            }
        }
    }
    out
}

/// The sandwich covariance of the coordinates: (JᵀJ)⁻¹ S (JᵀJ)⁻¹ with S the
/// Newey–West sum of the windows' score products up to `lag` hours apart
/// (a window's score sums its `block` residuals: H of the air, and H of the
/// water on a pipe-heated greenhouse). Also returns the naive σ̂²(JᵀJ)⁻¹.
pub(super) fn covariances(
    plan: &WindowPlan,
    r: &[f64],
    j: &[Vec<f64>],
    block: usize,
    lag: usize,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let p = j.first().map_or(0, Vec::len);
    let bread = psd_inverse(&gram(j));
    let scores: Vec<Vec<f64>> = (0..plan.windows.len())
        .map(|w| {
            let mut s = vec![0.0; p];
            for k in 0..block {
                let i = w * block + k;
                for (sc, jc) in s.iter_mut().zip(&j[i]) {
                    *sc += jc * r[i];
                }
            }
            s
        })
        .collect();
    let mut meat = vec![vec![0.0; p]; p];
    for (a, sa) in scores.iter().enumerate() {
        let ta = plan.windows[a].start;
        for (b, sb) in scores.iter().enumerate().skip(a) {
            let gap = plan.windows[b].start - ta;
            if gap > lag {
                break;
            }
            let w = 1.0 - gap as f64 / (lag + 1) as f64;
            for x in 0..p {
                for y in 0..p {
                    let v = sa[x] * sb[y];
                    if a == b {
                        meat[x][y] += v;
                    } else {
                        meat[x][y] += w * (v + sb[x] * sa[y]);
                    }
                }
            }
        }
    }
    let bread_m = to_mat(&bread);
    let sandwich = to_rows((&bread_m * to_mat(&meat) * &bread_m).as_ref());
    let n_res = r.iter().filter(|v| **v != 0.0).count();
    let dof = n_res.saturating_sub(p).max(1) as f64;
    let sigma2 = 2.0 * half_sum_sq(r) / dof;
    let naive = bread
        .iter()
        .map(|row| row.iter().map(|v| v * sigma2).collect())
        .collect();
    (sandwich, naive)
}
