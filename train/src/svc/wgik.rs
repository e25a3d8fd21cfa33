//! The weighted generalized intersection kernel (WGIK) of Shang, Huang & You
//! (2017): K(u, v) = Σ_k l_k − ‖Q(u − v)‖₁ with Q = Σ^{-1/2}.
//!
//! Requirements on the problem: at least two samples, all of the same
//! dimension d ≥ 1, all finite, and not all identical (Σ ≠ 0).
//!
//! Whitening: Σ is the sample covariance (divisor N − 1). Its eigenvalues are
//! floored at [`EIGENVALUE_FLOOR`] × the largest, because the solar errors are
//! exactly zero at night: many samples are identical and some directions
//! carry almost no variance; without the floor Σ^{-1/2} would blow them up to
//! ~1e8 and the set would be a needle along them.
//!
//! Offsets: K is positive definite when l_k exceeds the spread
//! max_i q_kᵀu⁽ⁱ⁾ − min_i q_kᵀu⁽ⁱ⁾ of the k-th whitened coordinate (the
//! one-dimensional kernel l − |x − y| is then a triangle kernel with support
//! wider than the data). We take l_k = (1 + [`OFFSET_MARGIN`]) × spread_k,
//! and at least [`OFFSET_MARGIN`] for a coordinate without spread.
//!
//! ## Reference
//! C. Shang, X. Huang, F. You, "Data-driven robust optimization based on
//! kernel learning", Computers & Chemical Engineering 106 (2017) 464–479,
//! Eqs. (21)–(25) (WGIK, its positive definiteness, the whitening).

// Index loops mirror the matrix formulas (D_ij, Σ_ab) they implement.
#![allow(clippy::needless_range_loop)]

use faer::{Mat, Side};

use super::SvcError;

/// Eigenvalues of Σ below this fraction of the largest are raised to it.
pub const EIGENVALUE_FLOOR: f64 = 1e-6;
/// Relative margin of l_k above the spread of the whitened coordinate k.
pub const OFFSET_MARGIN: f64 = 1e-3;

/// Q = Σ^{-1/2} (d × d, symmetric, rows stored as `Vec`s) of `samples`.
pub fn whitening(samples: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, SvcError> {
    let n = samples.len();
    if n < 2 {
        return Err(SvcError::TooFewSamples { n });
    }
    let d = samples[0].len();
    if d == 0 {
        return Err(SvcError::EmptyDimension);
    }
    for (i, s) in samples.iter().enumerate() {
        if s.len() != d {
            return Err(SvcError::DimensionMismatch {
                index: i,
                len: s.len(),
                expected: d,
            });
        }
        if let Some(k) = s.iter().position(|v| !v.is_finite()) {
            return Err(SvcError::NonFinite { index: i, component: k });
        }
    }
    let mean: Vec<f64> = (0..d)
        .map(|k| samples.iter().map(|s| s[k]).sum::<f64>() / n as f64)
        .collect();
    let mut cov = Mat::<f64>::zeros(d, d);
    for s in samples {
        for a in 0..d {
            for b in 0..=a {
                cov[(a, b)] += (s[a] - mean[a]) * (s[b] - mean[b]);
            }
        }
    }
    for a in 0..d {
        for b in 0..=a {
            let v = cov[(a, b)] / (n - 1) as f64;
            cov[(a, b)] = v;
            cov[(b, a)] = v;
        }
    }
    let evd = cov
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| SvcError::Eigen(format!("{e:?}")))?;
    let u = evd.U();
    let s = evd.S().column_vector();
    let largest = (0..d).map(|k| s[k]).fold(0.0_f64, f64::max);
    if largest.is_nan() || largest <= 0.0 {
        return Err(SvcError::ZeroCovariance);
    }
    let floor = EIGENVALUE_FLOOR * largest;
    let inv_sqrt: Vec<f64> = (0..d).map(|k| 1.0 / s[k].max(floor).sqrt()).collect();
    let q = (0..d)
        .map(|a| {
            (0..d)
                .map(|b| (0..d).map(|k| u[(a, k)] * inv_sqrt[k] * u[(b, k)]).sum())
                .collect()
        })
        .collect();
    Ok(q)
}

/// Q u.
pub fn apply(q: &[Vec<f64>], u: &[f64]) -> Vec<f64> {
    q.iter()
        .map(|row| row.iter().zip(u).map(|(a, b)| a * b).sum())
        .collect()
}

/// WGIK offsets l_k from the whitened samples (see the module docs).
pub fn offsets(whitened: &[Vec<f64>]) -> Vec<f64> {
    let d = whitened.first().map_or(0, Vec::len);
    (0..d)
        .map(|k| {
            let (lo, hi) = whitened.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
                (lo.min(z[k]), hi.max(z[k]))
            });
            let spread = hi - lo;
            ((1.0 + OFFSET_MARGIN) * spread).max(OFFSET_MARGIN)
        })
        .collect()
}

/// D_ij = ‖z_i − z_j‖₁ of whitened samples, row-major N × N.
pub fn distance_matrix(whitened: &[Vec<f64>]) -> Vec<f64> {
    let n = whitened.len();
    let mut dist = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..i {
            let v: f64 = whitened[i].iter().zip(&whitened[j]).map(|(a, b)| (a - b).abs()).sum();
            dist[i * n + j] = v;
            dist[j * n + i] = v;
        }
    }
    dist
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    #[test]
    fn whitened_samples_have_unit_covariance() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let samples: Vec<Vec<f64>> = (0..400)
            .map(|_| {
                let a: f64 = rng.sample(StandardNormal);
                let b: f64 = rng.sample(StandardNormal);
                let c: f64 = rng.sample(StandardNormal);
                vec![3.0 * a, a + 0.5 * b, -2.0 * b + 0.1 * a + 0.3 * c]
            })
            .collect();
        let q = whitening(&samples).unwrap();
        let z: Vec<Vec<f64>> = samples.iter().map(|s| apply(&q, s)).collect();
        let n = z.len() as f64;
        for a in 0..3 {
            for b in 0..3 {
                let ma = z.iter().map(|v| v[a]).sum::<f64>() / n;
                let mb = z.iter().map(|v| v[b]).sum::<f64>() / n;
                let c = z.iter().map(|v| (v[a] - ma) * (v[b] - mb)).sum::<f64>() / (n - 1.0);
                let expected = if a == b { 1.0 } else { 0.0 };
                assert!((c - expected).abs() < 1e-9, "cov[{a}][{b}] = {c}");
            }
            // Q is symmetric.
            for b in 0..3 {
                assert!((q[a][b] - q[b][a]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn degenerate_direction_is_floored_not_inverted() {
        // Every sample has u_1 = 0 exactly (solar at a night lead).
        let samples: Vec<Vec<f64>> = (0..50).map(|i| vec![(i as f64 * 0.37).sin() * 100.0, 0.0]).collect();
        let q = whitening(&samples).unwrap();
        let var0 = {
            let m = samples.iter().map(|s| s[0]).sum::<f64>() / 50.0;
            samples.iter().map(|s| (s[0] - m).powi(2)).sum::<f64>() / 49.0
        };
        let expected = 1.0 / (EIGENVALUE_FLOOR * var0).sqrt();
        assert!(
            (q[1][1] - expected).abs() < 1e-6 * expected,
            "{} vs {expected}",
            q[1][1]
        );
        assert!((q[0][0] - 1.0 / var0.sqrt()).abs() < 1e-12);
        assert!(q.iter().flatten().all(|v| v.is_finite()));
    }

    #[test]
    fn all_identical_samples_are_refused() {
        let samples = vec![vec![0.0; 5]; 10];
        assert!(matches!(whitening(&samples), Err(SvcError::ZeroCovariance)));
        assert!(matches!(
            whitening(&samples[..1]),
            Err(SvcError::TooFewSamples { n: 1 })
        ));
    }

    #[test]
    fn wgik_gram_matrix_is_positive_semidefinite() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let samples: Vec<Vec<f64>> = (0..40)
            .map(|_| (0..4).map(|_| rng.sample(StandardNormal)).collect())
            .collect();
        let q = whitening(&samples).unwrap();
        let z: Vec<Vec<f64>> = samples.iter().map(|s| apply(&q, s)).collect();
        let l = offsets(&z);
        let dist = distance_matrix(&z);
        let c: f64 = l.iter().sum();
        let k = Mat::<f64>::from_fn(40, 40, |i, j| c - dist[i * 40 + j]);
        let eig = k.self_adjoint_eigenvalues(Side::Lower).unwrap();
        assert!(eig[0] > 0.0, "smallest eigenvalue {}", eig[0]);
        // With offsets at half the spread the kernel is no longer PD here:
        // the offset rule is what makes it PD, not luck.
        let c_half: f64 = l.iter().map(|v| 0.25 * v).sum();
        let k_half = Mat::<f64>::from_fn(40, 40, |i, j| c_half - dist[i * 40 + j]);
        let eig_half = k_half.self_adjoint_eigenvalues(Side::Lower).unwrap();
        assert!(eig_half[0] < 0.0, "smallest eigenvalue {}", eig_half[0]);
    }
}
