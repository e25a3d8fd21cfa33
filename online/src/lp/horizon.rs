//! Air temperature over the horizon as an affine function of the plan
//! (ARCHITECTURE §5): air_k = c_k + Σ_{j<k} g_{k−1−j} u_j + Σ_{i<k} d_{k−1−i}ᵀ w_i,
//! k = 1..H, with g_p = e_airᵀ A^p B_u and d_p = e_airᵀ A^p B_w (impulse
//! responses of the air node at lag p) and c_k the free response to x₀ and
//! the forecast v̂ (ground known).
//!
//! Units: g in K per kW (the LP's power unit), d in K per K of ambient error
//! and K per W/m² of solar error.

use crate::model::{DiscreteModel, AIR, V_AMBIENT, V_GROUND, V_SOLAR, W_AMBIENT, W_SOLAR};

#[derive(Debug, Clone)]
pub struct Horizon {
    pub h: usize,
    pub n: usize,
    /// A row-major n × n.
    a: Vec<f64>,
    /// B_v row-major n × 3.
    b_v: Vec<f64>,
    ground_c: f64,
    /// g_p [K/kW], p = 0..H−1.
    pub g_k_per_kw: Vec<f64>,
    /// d_p = (ambient [K/K], solar [K per W/m²]), p = 0..H−1.
    pub d: Vec<[f64; 2]>,
    x: Vec<f64>,
    x_next: Vec<f64>,
    /// A limited state ([`Horizon::with_limit`]): its index, its impulse
    /// response to u [K/kW] at lags 0..H−1, and this step's free response.
    pub limit: Option<LimitedNode>,
}

/// The response of one limited state (e.g. the pipe water) over the horizon.
#[derive(Debug, Clone)]
pub struct LimitedNode {
    pub node: usize,
    pub g_k_per_kw: Vec<f64>,
    /// Free response at k = 1..H (u = 0, w = 0) of the last [`Horizon::free_air`].
    pub free_c: Vec<f64>,
}

impl LimitedNode {
    /// Gain of state k (1-based) per kW of u_j.
    pub fn gain(&self, k: usize, j: usize) -> f64 {
        if j < k {
            self.g_k_per_kw[k - 1 - j]
        } else {
            0.0
        }
    }
}

impl Horizon {
    pub fn new(model: &DiscreteModel, horizon: usize, ground_c: f64) -> Horizon {
        let n = model.n_states();
        let a: Vec<f64> = model.a.iter().flat_map(|r| r.iter().copied()).collect();
        let b_v: Vec<f64> = model.b_v.iter().flat_map(|r| r.iter().copied()).collect();
        // row = e_airᵀ A^p, advanced by row ← row·A.
        let mut row = vec![0.0; n];
        row[AIR] = 1.0;
        let mut g = Vec::with_capacity(horizon);
        let mut d = Vec::with_capacity(horizon);
        for _ in 0..horizon {
            let dot = |col: &dyn Fn(usize) -> f64| (0..n).map(|i| row[i] * col(i)).sum::<f64>();
            g.push(1e3 * dot(&|i| model.b_u[i]));
            d.push([dot(&|i| model.b_w[i][W_AMBIENT]), dot(&|i| model.b_w[i][W_SOLAR])]);
            let next: Vec<f64> = (0..n).map(|j| (0..n).map(|i| row[i] * a[i * n + j]).sum()).collect();
            row = next;
        }
        Horizon {
            h: horizon,
            n,
            a,
            b_v,
            ground_c,
            g_k_per_kw: g,
            d,
            x: vec![0.0; n],
            x_next: vec![0.0; n],
            limit: None,
        }
    }

    /// Like [`Horizon::new`], also tracking state `node` (its gains
    /// e_nodeᵀ A^p B_u and its free response).
    pub fn with_limit(model: &DiscreteModel, horizon: usize, ground_c: f64, node: usize) -> Horizon {
        let mut hz = Horizon::new(model, horizon, ground_c);
        let n = hz.n;
        let mut row = vec![0.0; n];
        row[node] = 1.0;
        let mut g = Vec::with_capacity(horizon);
        for _ in 0..horizon {
            g.push(1e3 * (0..n).map(|i| row[i] * model.b_u[i]).sum::<f64>());
            row = (0..n).map(|j| (0..n).map(|i| row[i] * hz.a[i * n + j]).sum()).collect();
        }
        hz.limit = Some(LimitedNode {
            node,
            g_k_per_kw: g,
            free_c: vec![0.0; horizon],
        });
        hz
    }

    /// g_{k−1−j}: air at step k (1-based) per kW of u_j, zero unless j < k.
    pub fn gain(&self, k: usize, j: usize) -> f64 {
        if j < k {
            self.g_k_per_kw[k - 1 - j]
        } else {
            0.0
        }
    }

    /// d_{k−1−i}[c]: air at step k per unit of w_i component c (0 ambient, 1 solar).
    pub fn dist_gain(&self, k: usize, i: usize, c: usize) -> f64 {
        if i < k {
            self.d[k - 1 - i][c]
        } else {
            0.0
        }
    }

    /// c_k, k = 1..H, into `out` (length H): air with u = 0 and w = 0.
    pub fn free_air(&mut self, x0_c: &[f64], ambient_c: &[f64], solar_w_m2: &[f64], out: &mut [f64]) {
        let n = self.n;
        self.x.copy_from_slice(&x0_c[..n]);
        for k in 0..self.h {
            let mut v = [0.0; 3];
            v[V_SOLAR] = solar_w_m2[k];
            v[V_AMBIENT] = ambient_c[k];
            v[V_GROUND] = self.ground_c;
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| self.a[i * n + j] * self.x[j]).sum();
                let bv: f64 = (0..3).map(|j| self.b_v[i * 3 + j] * v[j]).sum();
                self.x_next[i] = ax + bv;
            }
            std::mem::swap(&mut self.x, &mut self.x_next);
            out[k] = self.x[AIR];
            if let Some(l) = self.limit.as_mut() {
                l.free_c[k] = self.x[l.node];
            }
        }
    }
}
