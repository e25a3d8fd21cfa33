//! Support vector clustering with the weighted generalized intersection
//! kernel (SVC-WGIK): the shape of a disturbance's past forecast errors as a
//! polytope D = {u : f(u) ≤ θ}, f(u) = Σ_{i∈SV} α_i ‖Q(u − u⁽ⁱ⁾)‖₁ (ARCHITECTURE §4.1).
//!
//! Requirements on the problem: N ≥ 2 training samples of one dimension d,
//! finite, not all identical; 0 < ν ≤ 1 (the box C = 1/(Nν) ≥ 1/N). Duplicate
//! samples are fine (the solar errors are exactly zero at night).
//!
//! Steps: whitening Q = Σ^{-1/2} and offsets l_k ([`wgik`]), the dual
//! max αᵀDα s.t. 0 ≤ α ≤ 1/(Nν), Σα = 1 ([`smo`], checked against
//! [`reference`]), then the classification of the samples by α:
//! support vectors α_i > tol, boundary support vectors tol < α_i < C − tol
//! (f = θ_train on them at the optimum), outliers α_i ≥ C − tol, with
//! tol = [`ALPHA_TOL`] × C. At least ⌈Nν⌉ samples are support vectors, and
//! at most ⌊Nν⌋ are outliers (ν bounds the training outlier fraction).
//!
//! ## Reference
//! C. Shang, X. Huang, F. You, "Data-driven robust optimization based on
//! kernel learning", Computers & Chemical Engineering 106 (2017) 464–479,
//! Eqs. (26)–(31) (the dual, the support vector classes, the polytope).

pub mod reference;
pub mod smo;
pub mod wgik;

pub use smo::SmoSettings;

/// α below this fraction of C counts as zero, above C(1 − it) as at the bound.
pub const ALPHA_TOL: f64 = 1e-6;

/// Why a set could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SvcError {
    #[error("SVC needs at least 2 training samples, got {n}")]
    TooFewSamples { n: usize },
    #[error("SVC samples have dimension 0")]
    EmptyDimension,
    #[error("SVC sample {index} has {len} components, expected {expected}")]
    DimensionMismatch { index: usize, len: usize, expected: usize },
    #[error("SVC sample {index} component {component} is not finite")]
    NonFinite { index: usize, component: usize },
    #[error("all SVC samples are identical (zero covariance): no set shape to learn")]
    ZeroCovariance,
    #[error("eigendecomposition of the sample covariance failed: {0}")]
    Eigen(String),
    #[error("nu = {nu} is outside (0, 1]")]
    BadNu { nu: f64 },
    #[error(transparent)]
    NotConverged(#[from] smo::SmoNotConverged),
}

/// A fitted SVC-WGIK model (before calibration of θ).
#[derive(Debug, Clone, PartialEq)]
pub struct SvcModel {
    /// d × d whitening matrix Σ^{-1/2}.
    pub q: Vec<Vec<f64>>,
    /// WGIK offsets l_k.
    pub l: Vec<f64>,
    pub nu: f64,
    pub n_train: usize,
    /// Indices (into the training samples) of the support vectors, ascending.
    pub sv_index: Vec<usize>,
    /// The support vectors u⁽ⁱ⁾ (raw, not whitened), n_sv × d.
    pub support_vectors: Vec<Vec<f64>>,
    /// α_i of the support vectors.
    pub alpha: Vec<f64>,
    pub n_bsv: usize,
    pub n_outliers: usize,
    /// f on the boundary support vectors (their mean; the KKT value −ρ/2).
    pub theta_train: f64,
    /// The dual objective αᵀDα and the solver's final KKT gap.
    pub objective: f64,
    pub kkt_gap: f64,
    pub iterations: usize,
}

impl SvcModel {
    /// f(u) = Σ_{i∈SV} α_i ‖Q(u − u⁽ⁱ⁾)‖₁.
    pub fn score(&self, u: &[f64]) -> f64 {
        let z = wgik::apply(&self.q, u);
        self.support_vectors
            .iter()
            .zip(&self.alpha)
            .map(|(sv, &a)| {
                let zs = wgik::apply(&self.q, sv);
                a * z.iter().zip(&zs).map(|(x, y)| (x - y).abs()).sum::<f64>()
            })
            .sum()
    }

    pub fn n_sv(&self) -> usize {
        self.alpha.len()
    }
}

/// Fit the SVC-WGIK model to `samples` with outlier fraction bound `nu`.
pub fn fit_svc(samples: &[Vec<f64>], nu: f64, settings: SmoSettings) -> Result<SvcModel, SvcError> {
    if !(nu > 0.0 && nu <= 1.0) {
        return Err(SvcError::BadNu { nu });
    }
    let q = wgik::whitening(samples)?;
    let z: Vec<Vec<f64>> = samples.iter().map(|u| wgik::apply(&q, u)).collect();
    let l = wgik::offsets(&z);
    let n = samples.len();
    let dist = wgik::distance_matrix(&z);
    let c_box = 1.0 / (n as f64 * nu);
    let sol = smo::solve(&dist, n, c_box, settings)?;
    let tol = ALPHA_TOL * c_box;
    let mut sv_index = Vec::new();
    let mut bsv_scores = Vec::new();
    let mut n_outliers = 0;
    let (mut inside_max, mut outlier_min) = (f64::NEG_INFINITY, f64::INFINITY);
    for (i, &a) in sol.alpha.iter().enumerate() {
        if a > tol {
            sv_index.push(i);
            if a < c_box - tol {
                bsv_scores.push(sol.scores[i]);
            } else {
                n_outliers += 1;
                outlier_min = outlier_min.min(sol.scores[i]);
            }
        } else {
            inside_max = inside_max.max(sol.scores[i]);
        }
    }
    // f at the support vectors only (the dropped α ≤ tol change f by < tol·max D).
    let theta_train = if bsv_scores.is_empty() {
        0.5 * (inside_max.max(0.0)
            + if outlier_min.is_finite() {
                outlier_min
            } else {
                inside_max
            })
    } else {
        bsv_scores.iter().sum::<f64>() / bsv_scores.len() as f64
    };
    Ok(SvcModel {
        support_vectors: sv_index.iter().map(|&i| samples[i].clone()).collect(),
        alpha: sv_index.iter().map(|&i| sol.alpha[i]).collect(),
        n_bsv: bsv_scores.len(),
        n_outliers,
        sv_index,
        q,
        l,
        nu,
        n_train: n,
        theta_train,
        objective: sol.objective,
        kkt_gap: sol.kkt_gap,
        iterations: sol.iterations,
    })
}

#[cfg(test)]
mod tests;
