//! max gᵀw over an SVC set without the physical bound, in closed form: a
//! separable resource allocation, no LP.

use crate::sets::SvcPolytope;

/// max gᵀw over an SVC polytope without the physical bound, in closed form.
/// With v = Qw the set reads Σ_l F_l(v_l) ≤ θ, F_l(t) = Σ_i α_i |t − (Qu⁽ⁱ⁾)_l|
/// convex piecewise linear, and the objective is g̃ᵀv with g̃ = Q⁻ᵀg: a
/// separable resource allocation. Every v_l starts at a minimiser of F_l
/// (a weighted median), which spends Σ_l F_l(m_l) of θ; the rest buys, in
/// order of gain per unit of budget |g̃_l| / |F_l'|, the segments between
/// breakpoints outward in the direction of g̃_l's sign (within a coordinate
/// the slopes grow outward, so the global order respects each coordinate's),
/// the last one unbounded with slope Σα. Exact, O(d·n log(d·n)), no LP.
pub(super) struct SeparableSupport {
    d: usize,
    /// Q⁻¹ row-major (g̃_l = Σ_j Q⁻¹_{jl} g_j).
    q_inv: Vec<f64>,
    /// Per coordinate: centres ascending with their α.
    sorted: Vec<Vec<(f64, f64)>>,
    /// Per coordinate: index of the weighted median in `sorted`.
    median: Vec<usize>,
    /// Per coordinate: α mass strictly left of the median in `sorted`.
    left_of_median: Vec<f64>,
    /// θ − Σ_l F_l(m_l) (≥ 0: the set is not empty).
    budget: f64,
    sum_alpha: f64,
    g_tilde: Vec<f64>,
    /// (gain per unit budget, length, slope, |g̃|) of the candidate segments.
    segments: Vec<(f64, f64, f64, f64)>,
}

impl SeparableSupport {
    /// `None` when Q is singular or the set is empty (the caller keeps the LP).
    pub(super) fn new(poly: &SvcPolytope) -> Option<SeparableSupport> {
        let d = poly.d;
        let q_inv = invert(&poly.q, d)?;
        let sum_alpha: f64 = poly.alpha.iter().sum();
        if sum_alpha.is_nan() || sum_alpha <= 0.0 {
            return None;
        }
        let mut sorted = Vec::with_capacity(d);
        let mut median = Vec::with_capacity(d);
        let mut left_of_median = Vec::with_capacity(d);
        let mut base = 0.0;
        for l in 0..d {
            let mut c: Vec<(f64, f64)> = (0..poly.n_sv()).map(|i| (poly.center(i, l), poly.alpha[i])).collect();
            c.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut cum = 0.0;
            let mut k_med = c.len() - 1;
            for (k, &(_, a)) in c.iter().enumerate() {
                cum += a;
                if 2.0 * cum >= sum_alpha {
                    k_med = k;
                    break;
                }
            }
            let m = c[k_med].0;
            base += c.iter().map(|&(x, a)| a * (m - x).abs()).sum::<f64>();
            left_of_median.push(c[..k_med].iter().map(|p| p.1).sum());
            sorted.push(c);
            median.push(k_med);
        }
        let budget = poly.theta - base;
        if budget.is_nan() || budget < 0.0 {
            return None;
        }
        let n = poly.n_sv();
        Some(SeparableSupport {
            d,
            q_inv,
            sorted,
            median,
            left_of_median,
            budget,
            sum_alpha,
            g_tilde: vec![0.0; d],
            segments: Vec::with_capacity(d * (n + 1)),
        })
    }

    /// max over the set of gᵀw with g = sign·c.
    pub(super) fn support(&mut self, c: &[f64], sign: f64) -> f64 {
        let d = self.d;
        for l in 0..d {
            self.g_tilde[l] = sign * (0..d).map(|j| self.q_inv[j * d + l] * c[j]).sum::<f64>();
        }
        self.segments.clear();
        let (a_tot, mut value, mut free_gain) = (self.sum_alpha, 0.0, 0.0);
        for l in 0..d {
            let (gl, c, km) = (self.g_tilde[l], &self.sorted[l], self.median[l]);
            value += gl * c[km].0;
            if gl == 0.0 {
                continue;
            }
            let abs_g = gl.abs();
            let left_of_median = self.left_of_median[l];
            if gl > 0.0 {
                let mut left = left_of_median + c[km].1;
                for k in km..c.len() - 1 {
                    let slope = 2.0 * left - a_tot;
                    let len = c[k + 1].0 - c[k].0;
                    if slope <= 0.0 {
                        free_gain += abs_g * len;
                    } else if len > 0.0 {
                        self.segments.push((abs_g / slope, len, slope, abs_g));
                    }
                    left += c[k + 1].1;
                }
            } else {
                let mut left = left_of_median;
                for k in (1..=km).rev() {
                    let slope = a_tot - 2.0 * left;
                    let len = c[k].0 - c[k - 1].0;
                    if slope <= 0.0 {
                        free_gain += abs_g * len;
                    } else if len > 0.0 {
                        self.segments.push((abs_g / slope, len, slope, abs_g));
                    }
                    left -= c[k - 1].1;
                }
            }
            self.segments.push((abs_g / a_tot, f64::INFINITY, a_tot, abs_g));
        }
        // Unstable sort: no allocation on the step's path; ties are equal rates.
        self.segments.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
        let mut left = self.budget;
        let mut gain = free_gain;
        for &(_, len, slope, abs_g) in &self.segments {
            if left <= 0.0 {
                break;
            }
            let cost = slope * len;
            if cost <= left {
                gain += abs_g * len;
                left -= cost;
            } else {
                gain += abs_g * left / slope;
                left = 0.0;
            }
        }
        value + gain
    }
}

/// Inverse of a d × d row-major matrix by Gauss–Jordan with partial pivoting;
/// `None` if a pivot is below 1e-12 of the largest entry.
fn invert(m: &[f64], d: usize) -> Option<Vec<f64>> {
    let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let mut a = m.to_vec();
    let mut inv = vec![0.0; d * d];
    for i in 0..d {
        inv[i * d + i] = 1.0;
    }
    for col in 0..d {
        let piv = (col..d).max_by(|&x, &y| a[x * d + col].abs().total_cmp(&a[y * d + col].abs()))?;
        if a[piv * d + col].abs() < 1e-12 * scale {
            return None;
        }
        if piv != col {
            for k in 0..d {
                a.swap(piv * d + k, col * d + k);
                inv.swap(piv * d + k, col * d + k);
            }
        }
        let p = a[col * d + col];
        for k in 0..d {
            a[col * d + k] /= p;
            inv[col * d + k] /= p;
        }
        for r in 0..d {
            if r != col {
                let f = a[r * d + col];
                if f != 0.0 {
                    for k in 0..d {
                        a[r * d + k] -= f * a[col * d + k];
                        inv[r * d + k] -= f * inv[col * d + k];
                    }
                }
            }
        }
    }
    Some(inv)
}
