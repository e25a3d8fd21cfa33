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

/// Steady-state predictor gain L = A P Cᵀ (C P Cᵀ + r)⁻¹ for C = e_airᵀ,
/// P the fixed point of the Riccati recursion
/// P⁺ = A P Aᵀ + Q − A P Cᵀ (C P Cᵀ + r)⁻¹ C P Aᵀ with Q = diag(`process_noise_k2`).
/// Computed by iterating the recursion from P = Q; the offline fit computes
/// the artifact's gain, this is the reference for checks and examples.
pub fn steady_state_gain(model: &DiscreteModel, process_noise_k2: &[f64], measurement_noise_k2: f64) -> Vec<f64> {
    riccati(model, process_noise_k2, measurement_noise_k2).0
}

/// One step of the Riccati recursion: (L, P⁺) from P.
fn riccati_step(a: &[Vec<f64>], p: &[Vec<f64>], q: &[f64], r: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let ap: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| (0..n).map(|k| a[i][k] * p[k][j]).sum()).collect())
        .collect();
    let apc: Vec<f64> = (0..n).map(|i| ap[i][AIR]).collect();
    let s = p[AIR][AIR] + r;
    let gain: Vec<f64> = apc.iter().map(|v| v / s).collect();
    let next = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let apat: f64 = (0..n).map(|k| ap[i][k] * a[j][k]).sum();
                    let qij = if i == j { q[i] } else { 0.0 };
                    apat + qij - apc[i] * apc[j] / s
                })
                .collect()
        })
        .collect();
    (gain, next)
}

/// The converged (L, P).
fn riccati(model: &DiscreteModel, process_noise_k2: &[f64], measurement_noise_k2: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = model.n_states();
    let a = &model.a;
    let mut p: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if i == j { process_noise_k2[i] } else { 0.0 }).collect())
        .collect();
    let mut gain = vec![0.0; n];
    for _ in 0..100_000 {
        let (next_gain, next) = riccati_step(a, &p, process_noise_k2, measurement_noise_k2);
        let change: f64 = (0..n).map(|i| (next_gain[i] - gain[i]).abs()).fold(0.0, f64::max);
        p = next;
        gain = next_gain;
        if change < 1e-15 {
            break;
        }
    }
    (gain, p)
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

    /// The gain comes from a fixed point of the Riccati recursion (one more
    /// step leaves P unchanged) and A − L C is stable (spectral radius by
    /// power iteration).
    #[test]
    fn steady_state_gain_is_a_fixed_point_and_stabilises() {
        let model = crate::encoding::fixture::greenhouse_model();
        let q = [0.05, 0.01, 0.2, 0.2];
        let (gain, p) = riccati(&model, &q, 0.01);
        assert_eq!(gain, steady_state_gain(&model, &q, 0.01));
        let n = model.n_states();
        let (_, p_next) = riccati_step(&model.a, &p, &q, 0.01);
        let residual = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| (p_next[i][j] - p[i][j]).abs());
        let scale = p.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(
            residual.fold(0.0, f64::max) <= 1e-9 * scale,
            "Riccati residual too large"
        );
        assert!((0..n).all(|i| p[i][i] > 0.0), "P must be positive definite");
        let closed: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| model.a[i][j] - if j == AIR { gain[i] } else { 0.0 })
                    .collect()
            })
            .collect();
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
}
