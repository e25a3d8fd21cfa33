//! Steady-state Kalman predictor for requests that give only the air
//! temperature: x̂_{t+1|t} = A x̂_{t|t−1} + B_u u_t + B_v v_t + L (y_t − x̂_air,t|t−1).
//!
//! Noise assumptions (recorded in the artifact's `estimator`, and used
//! offline to compute L): process noise on each node, white, independent
//! across nodes with variances `process_noise_k2` [K²] per step; the air
//! measurement y has white noise of variance `measurement_noise_k2` [K²];
//! the disturbance acting over the hour is taken to be the forecast for lead 0
//! (its error is part of the process noise) and the ground temperature is the
//! site's.
//!
//! Use across requests. The filter advances one model step (Δt) per request:
//! - the first request, or one after a gap (not exactly Δt after the last
//!   recorded hour), initialises every node to the measured air temperature;
//! - a request exactly Δt after the last recorded hour predicts from it
//!   with the heating that was answered and that hour's lead-0 forecast;
//! - a request for the same hour again (another mode, say) reuses that
//!   hour's prediction and replaces what was recorded for it;
//! - a request with the full state records that state exactly, so an air-only
//!   request an hour later predicts from it.
//!
//! The controller plans from the prediction with the air node set to the
//! measurement: the floor constraints are on the air, which is measured.

use crate::artifact::Artifact;
use crate::linalg::mat_mul;
use crate::model::{DiscreteModel, AIR};

/// How the state for a request was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimateKind {
    /// No usable previous hour: every node set to the measured air.
    Initialised,
    /// One step of the predictor from the previous hour.
    Predicted,
    /// The same hour as the previous request: its prediction again.
    Repeated,
}

impl EstimateKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EstimateKind::Initialised => "initialised",
            EstimateKind::Predicted => "predicted",
            EstimateKind::Repeated => "repeated",
        }
    }
}

/// The estimate for one request.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// x̂_{t|t−1} (or the initialisation).
    pub prior_c: Vec<f64>,
    /// The state to plan from: the prior with the air node measured.
    pub state_c: Vec<f64>,
    pub kind: EstimateKind,
}

/// What was known and done at one hour, enough to predict the next.
#[derive(Debug, Clone, PartialEq)]
struct Record {
    time_utc: i64,
    prior_c: Vec<f64>,
    air_c: f64,
    heating_w: f64,
    v: [f64; 3],
}

#[derive(Debug, Clone)]
pub struct StateEstimator {
    model: DiscreteModel,
    gain: Vec<f64>,
    step_s: i64,
    last: Option<Record>,
}

impl StateEstimator {
    pub fn new(artifact: &Artifact) -> StateEstimator {
        StateEstimator {
            model: artifact.model.clone(),
            gain: artifact.estimator.gain.clone(),
            step_s: artifact.model.dt_s.round() as i64,
            last: None,
        }
    }

    /// The state at hour `time_utc` given the measured air temperature.
    pub fn estimate(&self, time_utc: i64, air_c: f64) -> Estimate {
        let n = self.model.n_states();
        let (prior_c, kind) = match &self.last {
            Some(r) if r.time_utc == time_utc => (r.prior_c.clone(), EstimateKind::Repeated),
            Some(r) if r.time_utc + self.step_s == time_utc => (self.predict(r), EstimateKind::Predicted),
            _ => (vec![air_c; n], EstimateKind::Initialised),
        };
        let mut state_c = prior_c.clone();
        state_c[AIR] = air_c;
        Estimate { prior_c, state_c, kind }
    }

    /// Record hour `time_utc`: the prior used (or the exactly known state),
    /// the measured air, the heating answered and the disturbance
    /// v = (solar, ambient, ground) assumed over the hour.
    pub fn record(&mut self, time_utc: i64, prior_c: &[f64], air_c: f64, heating_w: f64, v: [f64; 3]) {
        self.last = Some(Record {
            time_utc,
            prior_c: prior_c.to_vec(),
            air_c,
            heating_w,
            v,
        });
    }

    /// Forget the past: the next request initialises.
    pub fn reset(&mut self) {
        self.last = None;
    }

    fn predict(&self, r: &Record) -> Vec<f64> {
        let innovation = r.air_c - r.prior_c[AIR];
        let mut x = self.model.step(&r.prior_c, r.heating_w, &r.v);
        for (xi, li) in x.iter_mut().zip(&self.gain) {
            *xi += li * innovation;
        }
        x
    }
}

/// The Riccati iteration stops when max |P_{k+1} − P_k| ≤ this × max(1, max |P_k|) [K²].
pub const RICCATI_REL_TOL: f64 = 1e-12;
/// Riccati iterations before giving up.
pub const RICCATI_MAX_ITER: usize = 100_000;

/// The stabilising solution of the predictor Riccati equation and the gain it gives.
#[derive(Debug, Clone, PartialEq)]
pub struct RiccatiSolution {
    /// Steady-state one-step prediction error covariance P [K²], n × n.
    pub p_k2: Vec<Vec<f64>>,
    /// L, n.
    pub gain: Vec<f64>,
    /// Riccati iterations until the stopping rule held.
    pub iterations: usize,
}

/// The Riccati iteration did not meet [`RICCATI_REL_TOL`] in [`RICCATI_MAX_ITER`] steps.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the Riccati iteration did not converge in {iterations} iterations (last change {change_k2:e} K²)")]
pub struct RiccatiNoConvergence {
    pub iterations: usize,
    /// The last max |P_{k+1} − P_k| [K²].
    pub change_k2: f64,
}

fn transpose(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
    (0..a[0].len()).map(|j| a.iter().map(|row| row[j]).collect()).collect()
}

/// A P c with c = e_air: A times column AIR of P.
fn a_p_c(a: &[Vec<f64>], p: &[Vec<f64>]) -> Vec<f64> {
    let n = a.len();
    (0..n).map(|i| (0..n).map(|j| a[i][j] * p[j][AIR]).sum()).collect()
}

/// Solve the predictor Riccati equation for `model` measured at the air node,
///
///   P = A P Aᵀ + Q − A P c cᵀ P Aᵀ / (cᵀ P c + r),  L = A P c / (cᵀ P c + r),
///
/// with c = e_air, Q = diag(`process_noise_k2`) and r = `measurement_noise_k2`:
/// the recursion iterated from P = Q, symmetrised against rounding drift each
/// step, until the largest entry change is at most [`RICCATI_REL_TOL`] ×
/// max(1 K², max |P|). The offline fit computes the artifact's gain with it
/// (B. D. O. Anderson and J. B. Moore, *Optimal Filtering*, 1979, ch. 3–4).
#[allow(clippy::needless_range_loop)] // index loops mirror the Riccati formula
pub fn solve_predictor_riccati(
    model: &DiscreteModel,
    process_noise_k2: &[f64],
    measurement_noise_k2: f64,
) -> Result<RiccatiSolution, RiccatiNoConvergence> {
    let n = model.n_states();
    let a = &model.a;
    let a_t = transpose(a);
    let q = process_noise_k2;
    let r = measurement_noise_k2;
    let mut p: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if i == j { q[i] } else { 0.0 }).collect())
        .collect();
    let mut change = f64::INFINITY;
    for iteration in 1..=RICCATI_MAX_ITER {
        let apa = mat_mul(&mat_mul(a, &p), &a_t);
        let apc = a_p_c(a, &p);
        let s = p[AIR][AIR] + r;
        let mut next = apa;
        for i in 0..n {
            for j in 0..n {
                next[i][j] -= apc[i] * apc[j] / s;
            }
            next[i][i] += q[i];
        }
        // Symmetrise against rounding drift.
        for i in 0..n {
            for j in 0..i {
                let m = 0.5 * (next[i][j] + next[j][i]);
                next[i][j] = m;
                next[j][i] = m;
            }
        }
        change = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| (next[i][j] - p[i][j]).abs())
            .fold(0.0, f64::max);
        let scale = p.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        if next.iter().flatten().any(|v| !v.is_finite()) {
            // P overflowed (an unstable mode the air does not see): no solution.
            return Err(RiccatiNoConvergence {
                iterations: iteration,
                change_k2: f64::INFINITY,
            });
        }
        p = next;
        if change <= RICCATI_REL_TOL * scale {
            let apc = a_p_c(a, &p);
            let s = p[AIR][AIR] + r;
            return Ok(RiccatiSolution {
                gain: apc.iter().map(|v| v / s).collect(),
                p_k2: p,
                iterations: iteration,
            });
        }
    }
    Err(RiccatiNoConvergence {
        iterations: RICCATI_MAX_ITER,
        change_k2: change,
    })
}

/// The steady-state predictor gain L of [`solve_predictor_riccati`], for
/// checks and examples (the fixture's artifact).
///
/// # Panics
/// If the Riccati iteration does not converge (no stabilising solution, e.g.
/// an unstable mode the air measurement does not see).
pub fn steady_state_gain(model: &DiscreteModel, process_noise_k2: &[f64], measurement_noise_k2: f64) -> Vec<f64> {
    match solve_predictor_riccati(model, process_noise_k2, measurement_noise_k2) {
        Ok(solution) => solution.gain,
        Err(e) => panic!("{e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::fixture::example_artifact;

    fn disturbance(hour: i64) -> [f64; 3] {
        let phase = 2.0 * std::f64::consts::PI * (hour % 24) as f64 / 24.0;
        [(400.0 * phase.sin()).max(0.0), -3.0 + 5.0 * phase.cos(), 18.0]
    }

    /// With exact measurements of the plan model, the estimate of every node
    /// converges to the plant's, from a wrong initialisation.
    #[test]
    fn converges_to_true_state_with_exact_measurements() {
        let art = example_artifact(4);
        let mut est = StateEstimator::new(&art);
        let mut x_true = vec![16.0, 12.0, 2.0, 1.0];
        let t0 = 1_514_764_800;
        let mut first_error = 0.0;
        let mut last_error = f64::INFINITY;
        for hour in 0..168 {
            let t = t0 + 3600 * hour;
            let e = est.estimate(t, x_true[AIR]);
            assert_eq!(
                e.kind,
                if hour == 0 {
                    EstimateKind::Initialised
                } else {
                    EstimateKind::Predicted
                }
            );
            let error = e
                .state_c
                .iter()
                .zip(&x_true)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if hour == 0 {
                first_error = error;
            }
            last_error = error;
            let heating_w = 50_000.0 + 40_000.0 * ((hour % 7) as f64 / 7.0);
            let v = disturbance(hour);
            est.record(t, &e.prior_c, x_true[AIR], heating_w, v);
            x_true = art.model.step(&x_true, heating_w, &v);
        }
        assert!(
            first_error > 10.0,
            "the initialisation should be far off, was {first_error}"
        );
        assert!(last_error < 1e-6, "estimate error after 168 h: {last_error} K");
    }

    #[test]
    fn gaps_reinitialise_and_repeats_reuse() {
        let art = example_artifact(4);
        let mut est = StateEstimator::new(&art);
        let t0 = 1_514_764_800;
        let e0 = est.estimate(t0, 15.0);
        assert_eq!(e0.prior_c, vec![15.0; 4]);
        est.record(t0, &e0.prior_c, 15.0, 0.0, disturbance(0));
        let again = est.estimate(t0, 15.5);
        assert_eq!(again.kind, EstimateKind::Repeated);
        assert_eq!(again.prior_c, e0.prior_c);
        assert_eq!(again.state_c[AIR], 15.5);
        let next = est.estimate(t0 + 3600, 14.0);
        assert_eq!(next.kind, EstimateKind::Predicted);
        // With the innovation 0, the prediction is the model step itself.
        assert_eq!(next.prior_c, art.model.step(&e0.prior_c, 0.0, &disturbance(0)));
        let gap = est.estimate(t0 + 2 * 3600, 13.0);
        assert_eq!(gap.kind, EstimateKind::Initialised);
        assert_eq!(gap.prior_c, vec![13.0; 4]);
    }

    /// n × n product, written out independently of the solver's helpers.
    fn product(a: &[Vec<f64>], b: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = a.len();
        let mut out = vec![vec![0.0; b[0].len()]; n];
        for (i, row) in out.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                for k in 0..b.len() {
                    *v += a[i][k] * b[k][j];
                }
            }
        }
        out
    }

    fn transposed(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
        (0..a[0].len()).map(|j| a.iter().map(|row| row[j]).collect()).collect()
    }

    /// The solution satisfies the algebraic Riccati equation in its
    /// closed-loop (Joseph) form P = (A − L cᵀ) P (A − L cᵀ)ᵀ + Q + r L Lᵀ,
    /// a different arrangement than the recursion the solver iterates, with
    /// L = A P c / (cᵀ P c + r); P is symmetric positive definite and A − L cᵀ
    /// is stable (spectral radius by power iteration).
    #[test]
    fn steady_state_gain_satisfies_the_riccati_equation_and_stabilises() {
        let model = crate::encoding::fixture::greenhouse_model();
        let q = [0.05, 0.01, 0.2, 0.2];
        let r = 0.01;
        let sol = solve_predictor_riccati(&model, &q, r).unwrap();
        assert!(sol.iterations > 1 && sol.iterations < RICCATI_MAX_ITER);
        let (gain, p) = (&sol.gain, &sol.p_k2);
        assert_eq!(*gain, steady_state_gain(&model, &q, r));
        let n = model.n_states();
        let scale = p.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
        // L from P.
        let pc: Vec<f64> = (0..n).map(|i| p[i][AIR]).collect();
        for (row, l) in model.a.iter().zip(gain) {
            let apc: f64 = row.iter().zip(&pc).map(|(a, p)| a * p).sum();
            assert!((l - apc / (p[AIR][AIR] + r)).abs() <= 1e-12 * l.abs().max(1.0));
        }
        // P from L.
        let closed: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| model.a[i][j] - if j == AIR { gain[i] } else { 0.0 })
                    .collect()
            })
            .collect();
        let fpf = product(&product(&closed, p), &transposed(&closed));
        let mut residual = 0.0_f64;
        for i in 0..n {
            for j in 0..n {
                let rhs = fpf[i][j] + if i == j { q[i] } else { 0.0 } + r * gain[i] * gain[j];
                residual = residual.max((rhs - p[i][j]).abs());
                assert_eq!(p[i][j], p[j][i], "P must be symmetric");
            }
        }
        assert!(
            residual <= 1e-9 * scale,
            "Riccati residual {residual:e} (scale {scale})"
        );
        assert!((0..n).all(|i| p[i][i] > 0.0), "P must be positive definite");
        let mut v = vec![1.0; n];
        let mut norm = 0.0;
        for _ in 0..500 {
            let w: Vec<f64> = (0..n).map(|i| (0..n).map(|j| closed[i][j] * v[j]).sum()).collect();
            norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            v = w.iter().map(|x| x / norm).collect();
        }
        assert!(norm < 0.95, "spectral radius of A − L C ≈ {norm}");
        // A measurement above the estimate raises it.
        assert!(gain[AIR] > 0.0, "L_air = {}", gain[AIR]);
        // Larger measurement noise means trusting the measurement less.
        let noisy = steady_state_gain(&model, &q, 10.0);
        assert!(noisy[AIR] < gain[AIR]);
    }

    /// A mode the air measurement cannot see and that does not decay has no
    /// stabilising solution: the iteration reports it instead of returning a gain.
    #[test]
    fn undetectable_modes_that_do_not_decay_have_no_solution() {
        for (pole, iterations) in [(1.0, Some(RICCATI_MAX_ITER)), (1.1, None)] {
            let mut model = crate::encoding::fixture::greenhouse_model();
            let n = model.n_states();
            // The last node decoupled from the others: P grows by q (pole 1) or overflows (pole 1.1).
            for i in 0..n {
                model.a[i][n - 1] = 0.0;
                model.a[n - 1][i] = 0.0;
            }
            model.a[n - 1][n - 1] = pole;
            let err = solve_predictor_riccati(&model, &[0.05, 0.01, 0.2, 0.2], 0.01).unwrap_err();
            match iterations {
                Some(it) => {
                    assert_eq!(err.iterations, it);
                    assert!((err.change_k2 - 0.2).abs() < 1e-9, "{err}");
                }
                None => assert!(
                    err.iterations < RICCATI_MAX_ITER && err.change_k2.is_infinite(),
                    "{err}"
                ),
            }
            assert!(err.to_string().contains("did not converge"), "{err}");
        }
    }
}
