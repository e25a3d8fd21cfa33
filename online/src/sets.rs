//! Uncertainty sets as the LP sees them (ARCHITECTURE §4).
//!
//! Inside the LP the disturbance is scaled, w = S w̃ with S = diag(s_m) and
//! s_m the RMPC standard deviation σ_m of component m (ambient [K], solar
//! [W/m²]), so every w̃ component is O(1). The sets are rewritten once:
//! - SVC: f(w) = Σ_i α_i ‖Q(w − u⁽ⁱ⁾)‖₁ = Σ_i α_i ‖Q̃(w̃ − ũ⁽ⁱ⁾)‖₁ with
//!   Q̃ = Q S and ũ⁽ⁱ⁾ = S⁻¹u⁽ⁱ⁾, so Q̃ũ⁽ⁱ⁾ = Q u⁽ⁱ⁾ (kept as `centers`);
//! - budget: Σ_m |w_m|/σ_m = Σ_m |w̃_m| s_m/σ_m;
//! - physical bound B: w̃_sol,k ≥ −v̂_sol,k / s_k.
//!
//! Component order m: ambient leads 0..H, then solar leads 0..H.

use crate::artifact::SvcSet;

/// Per-component scale s_m (length 2H).
#[derive(Debug, Clone, PartialEq)]
pub struct WScale {
    pub s: Vec<f64>,
}

impl WScale {
    /// s_m = σ_m where σ_m is a positive finite number, else 1.
    pub fn from_sigma(sigma: &[f64]) -> WScale {
        WScale {
            s: sigma
                .iter()
                .map(|&v| if v.is_finite() && v > 0.0 { v } else { 1.0 })
                .collect(),
        }
    }

    pub fn unit(len: usize) -> WScale {
        WScale { s: vec![1.0; len] }
    }
}

/// Why a set cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SetError {
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> SetError {
    SetError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// D = {w̃ : Σ_i α_i ‖Q̃(w̃ − ũ⁽ⁱ⁾)‖₁ ≤ θ} ⊂ R^d in LP coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct SvcPolytope {
    pub d: usize,
    /// Q̃ row-major d × d.
    pub q: Vec<f64>,
    /// Q u⁽ⁱ⁾ row-major n_sv × d.
    pub centers: Vec<f64>,
    pub alpha: Vec<f64>,
    pub theta: f64,
}

impl SvcPolytope {
    /// `name` is used in errors (`sets.ambient`); `scale` are the s_m of this block.
    pub fn new(name: &str, set: &SvcSet, scale: &[f64]) -> Result<SvcPolytope, SetError> {
        let d = scale.len();
        if set.q.len() != d {
            return Err(invalid(
                format!("{name}.q"),
                format!("has {} rows, expected {d}", set.q.len()),
            ));
        }
        for (r, row) in set.q.iter().enumerate() {
            if row.len() != d {
                return Err(invalid(
                    format!("{name}.q[{r}]"),
                    format!("has {} entries, expected {d}", row.len()),
                ));
            }
            if row.iter().any(|v| !v.is_finite()) {
                return Err(invalid(format!("{name}.q[{r}]"), "is not finite"));
            }
        }
        let n_sv = set.support_vectors.len();
        if n_sv == 0 {
            return Err(invalid(format!("{name}.support_vectors"), "is empty"));
        }
        if set.alpha.len() != n_sv {
            return Err(invalid(
                format!("{name}.alpha"),
                format!("has {} entries, expected {n_sv}", set.alpha.len()),
            ));
        }
        if let Some(i) = set.alpha.iter().position(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err(invalid(format!("{name}.alpha[{i}]"), "is not a finite number ≥ 0"));
        }
        if !(set.theta.is_finite() && set.theta >= 0.0) {
            return Err(invalid(format!("{name}.theta"), "is not a finite number ≥ 0"));
        }
        let mut q = vec![0.0; d * d];
        for r in 0..d {
            for c in 0..d {
                q[r * d + c] = set.q[r][c] * scale[c];
            }
        }
        let mut centers = vec![0.0; n_sv * d];
        for (i, sv) in set.support_vectors.iter().enumerate() {
            if sv.len() != d {
                return Err(invalid(
                    format!("{name}.support_vectors[{i}]"),
                    format!("has {} entries, expected {d}", sv.len()),
                ));
            }
            if sv.iter().any(|v| !v.is_finite()) {
                return Err(invalid(format!("{name}.support_vectors[{i}]"), "is not finite"));
            }
            for r in 0..d {
                centers[i * d + r] = (0..d).map(|c| set.q[r][c] * sv[c]).sum();
            }
        }
        Ok(SvcPolytope {
            d,
            q,
            centers,
            alpha: set.alpha.clone(),
            theta: set.theta,
        })
    }

    pub fn n_sv(&self) -> usize {
        self.alpha.len()
    }

    /// Q̃[r][c].
    pub fn q_at(&self, r: usize, c: usize) -> f64 {
        self.q[r * self.d + c]
    }

    /// (Q u⁽ⁱ⁾)_r.
    pub fn center(&self, i: usize, r: usize) -> f64 {
        self.centers[i * self.d + r]
    }

    /// f(w̃) in LP coordinates.
    pub fn score(&self, w: &[f64]) -> f64 {
        let d = self.d;
        (0..self.n_sv())
            .map(|i| {
                let l1: f64 = (0..d)
                    .map(|r| ((0..d).map(|c| self.q_at(r, c) * w[c]).sum::<f64>() - self.center(i, r)).abs())
                    .sum();
                self.alpha[i] * l1
            })
            .sum()
    }
}

/// W_Ω = {w̃ : Σ_m |w̃_m| / σ̃_m ≤ Ω} in LP coordinates, σ̃_m = σ_m / s_m
/// (σ̃_m = 0 pins w̃_m = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetSet {
    pub sigma: Vec<f64>,
    pub omega: f64,
}

impl BudgetSet {
    pub fn new(sigma: &[f64], scale: &WScale, omega: f64) -> Result<BudgetSet, SetError> {
        if sigma.len() != scale.s.len() {
            return Err(invalid(
                "rmpc_sigma",
                format!("has {} entries, expected {}", sigma.len(), scale.s.len()),
            ));
        }
        if let Some(m) = sigma.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(invalid(format!("rmpc_sigma[{m}]"), "is not a finite number ≥ 0"));
        }
        if !(omega.is_finite() && omega >= 0.0) {
            return Err(invalid("omega", format!("{omega} is not a finite number ≥ 0")));
        }
        Ok(BudgetSet {
            sigma: sigma.iter().zip(&scale.s).map(|(v, s)| v / s).collect(),
            omega,
        })
    }
}
