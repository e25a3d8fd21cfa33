//! The discrete-time greenhouse model the controller plans with:
//! x⁺ = A x + B_u u + B_v v, with w = (ambient, solar) entering through B_w
//! (the columns of B_v for the uncertain disturbances).
//!
//! Units: states in °C, heating power u in W, disturbances
//! v = (solar GHI [W/m²], ambient [°C], ground [°C]). Matrices are stored as
//! rows (`a[i][j]`), which is also how they appear in JSON.

use serde::{Deserialize, Serialize};

/// Index of the air node in the state vector.
pub const AIR: usize = 0;
/// Disturbance order in v.
pub const V_SOLAR: usize = 0;
pub const V_AMBIENT: usize = 1;
pub const V_GROUND: usize = 2;
/// Uncertain-disturbance order in w (ARCHITECTURE §2.2).
pub const W_AMBIENT: usize = 0;
pub const W_SOLAR: usize = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscreteModel {
    /// State names, air first (`air`, `floor`, `roof`, `wall` for the 4-node model).
    pub states: Vec<String>,
    /// Disturbance names in v order.
    pub disturbances: Vec<String>,
    /// Sampling time [s].
    pub dt_s: f64,
    /// n × n.
    pub a: Vec<Vec<f64>>,
    /// n, [K per W].
    pub b_u: Vec<f64>,
    /// n × 3, columns (solar, ambient, ground).
    pub b_v: Vec<Vec<f64>>,
    /// n × 2, columns (ambient, solar).
    pub b_w: Vec<Vec<f64>>,
}

impl DiscreteModel {
    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// One step: x⁺ = A x + B_u u + B_v v.
    pub fn step(&self, x: &[f64], u_w: f64, v: &[f64; 3]) -> Vec<f64> {
        let n = self.n_states();
        (0..n)
            .map(|i| {
                let ax: f64 = (0..n).map(|j| self.a[i][j] * x[j]).sum();
                let bv: f64 = (0..3).map(|j| self.b_v[i][j] * v[j]).sum();
                ax + self.b_u[i] * u_w + bv
            })
            .collect()
    }

    /// Dimensions and finiteness; `Err` names the first offending field.
    pub fn check(&self) -> Result<(), String> {
        let n = self.states.len();
        if n == 0 {
            return Err("model.states is empty".into());
        }
        if self.disturbances.len() != 3 {
            return Err(format!(
                "model.disturbances has {} entries, expected 3",
                self.disturbances.len()
            ));
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(format!("model.dt_s = {} is not a positive number", self.dt_s));
        }
        check_matrix("model.a", &self.a, n, n)?;
        check_matrix("model.b_v", &self.b_v, n, 3)?;
        check_matrix("model.b_w", &self.b_w, n, 2)?;
        if self.b_u.len() != n {
            return Err(format!("model.b_u has {} entries, expected {n}", self.b_u.len()));
        }
        if let Some(i) = self.b_u.iter().position(|v| !v.is_finite()) {
            return Err(format!("model.b_u[{i}] is not finite"));
        }
        Ok(())
    }
}

/// Check that `m` is `rows × cols` of finite numbers; the error names `field`.
pub fn check_matrix(field: &str, m: &[Vec<f64>], rows: usize, cols: usize) -> Result<(), String> {
    if m.len() != rows {
        return Err(format!("{field} has {} rows, expected {rows}", m.len()));
    }
    for (i, row) in m.iter().enumerate() {
        if row.len() != cols {
            return Err(format!("{field}[{i}] has {} columns, expected {cols}", row.len()));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(format!("{field}[{i}][{j}] is not finite"));
        }
    }
    Ok(())
}
