//! The plan a step returns: an affine disturbance feedback (ARCHITECTURE §5.1).

use serde::Serialize;

/// Affine disturbance feedback u_j = h_j + Σ_{i<j} M_{j,i} w_i.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Policy {
    /// h_j [W], j = 0..H−1.
    pub h_w: Vec<f64>,
    /// H rows of 2H entries: `m[j][2i]` [W per K of ambient error at lead i],
    /// `m[j][2i + 1]` [W per W/m² of solar error at lead i]; zero for i ≥ j.
    pub m: Vec<Vec<f64>>,
}

impl Policy {
    /// The plan `h_w` without feedback (M = 0).
    pub fn open_loop(h_w: Vec<f64>) -> Policy {
        let h = h_w.len();
        Policy {
            h_w,
            m: vec![vec![0.0; 2 * h]; h],
        }
    }

    /// The same power `u_w` [W] at every hour of an H-hour plan, M = 0.
    pub fn constant(u_w: f64, h: usize) -> Policy {
        Policy::open_loop(vec![u_w; h])
    }
}
