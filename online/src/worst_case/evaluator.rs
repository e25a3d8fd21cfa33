//! The worst case of a policy: (h, M) propagated through the model as an
//! affine function of w, each constrained quantity minimised over the set
//! by the [`Oracle`] of its leads.

use super::error::WorstCaseError;
use super::oracle::{Method, Oracle, OracleSet};
use crate::model::{DiscreteModel, AIR, V_AMBIENT, V_GROUND, V_SOLAR, W_AMBIENT, W_SOLAR};
use crate::policy::Policy;

/// Minimum and maximum of each constrained quantity over the set.
#[derive(Debug, Clone, PartialEq)]
pub struct WorstCaseReport {
    /// min over the set of air at k = 1..H [°C].
    pub air_min_c: Vec<f64>,
    /// min / max over the set of u_j, j = 0..H−1 [W].
    pub u_min_w: Vec<f64>,
    pub u_max_w: Vec<f64>,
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
        let oracle = Oracle::new(set, horizon, physical_bounds, method)?;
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
        Ok(e0 + self.oracle.min(&self.coef_r, h, leads)?)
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
        self.oracle.set_bound(&self.bound_r, h)?;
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
