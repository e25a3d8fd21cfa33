//! steady-state Kalman predictor gain $L = A P c / (c^\top P c + r)$ for the air temperature measurement
//!
//! The online estimator is the one-step predictor (ARCHITECTURE §6, `Estimator`):
//!
//!   x̂⁺ = A x̂ + B_u u + B_v v + L (y − x̂_air),
//!
//! with y the measured air temperature of the current hour and c = e_air.
//! Its error e = x − x̂ evolves as e⁺ = (A − L cᵀ) e + process noise − L ·
//! measurement noise, so A − L cᵀ must be stable. P is the stabilizing
//! solution of the discrete algebraic Riccati equation of the predictor,
//!
//!   P = A P Aᵀ + Q − A P c cᵀ P Aᵀ / (cᵀ P c + r),
//!
//! found by iterating it from P = Q until the largest entry change is below
//! [`RICCATI_REL_TOL`] × max(1 K², max |P|). The solver is the controller
//! crate's ([`ddrmpc_online::estimator::solve_predictor_riccati`]), so the
//! offline fit and the online checks share one implementation; this module
//! adds the noise assumptions and the model check.
//!
//! Noise assumptions ([`NoiseAssumptions::default`]): independent per-hour
//! process noise of std 0.3 K on the air node (unmodelled ventilation, plant
//! transpiration, heater delivery) and 0.1 K on the other nodes, and an air
//! temperature sensor of std 0.2 K.
//!
//! ## Reference
//! B. D. O. Anderson and J. B. Moore, *Optimal Filtering*, Prentice-Hall,
//! 1979, ch. 3–4 (the one-step predictor and its Riccati equation).

use ddrmpc_online::artifact::Estimator;
use ddrmpc_online::estimator::{solve_predictor_riccati, RiccatiNoConvergence};
pub use ddrmpc_online::estimator::{RICCATI_MAX_ITER, RICCATI_REL_TOL};
use ddrmpc_online::model::{DiscreteModel, AIR};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseAssumptions {
    /// Per-hour process noise std on the air node [K].
    pub process_std_air_k: f64,
    /// Per-hour process noise std on every other node [K].
    pub process_std_other_k: f64,
    /// Air temperature measurement noise std [K].
    pub measurement_std_k: f64,
}

impl Default for NoiseAssumptions {
    fn default() -> Self {
        NoiseAssumptions {
            process_std_air_k: 0.3,
            process_std_other_k: 0.1,
            measurement_std_k: 0.2,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum KalmanError {
    #[error("noise.{field} = {value}: must be a finite number greater than zero")]
    BadNoise { field: &'static str, value: f64 },
    #[error("the Riccati iteration did not converge in {iterations} iterations (last change {change_k2:e} K²)")]
    NoConvergence { iterations: usize, change_k2: f64 },
    #[error("model: {0}")]
    Model(String),
}

/// The stabilizing Riccati solution and the predictor gain it gives.
#[derive(Debug, Clone, PartialEq)]
pub struct SteadyStatePredictor {
    /// Steady-state one-step prediction error covariance [K²], n × n.
    pub p_k2: Vec<Vec<f64>>,
    /// L, n.
    pub gain: Vec<f64>,
    pub iterations: usize,
}

impl NoiseAssumptions {
    fn check(&self) -> Result<(), KalmanError> {
        for (field, value) in [
            ("process_std_air_k", self.process_std_air_k),
            ("process_std_other_k", self.process_std_other_k),
            ("measurement_std_k", self.measurement_std_k),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(KalmanError::BadNoise { field, value });
            }
        }
        Ok(())
    }

    /// Diagonal of Q [K²].
    pub fn process_noise_k2(&self, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                if i == AIR {
                    self.process_std_air_k.powi(2)
                } else {
                    self.process_std_other_k.powi(2)
                }
            })
            .collect()
    }
}

impl From<RiccatiNoConvergence> for KalmanError {
    fn from(e: RiccatiNoConvergence) -> Self {
        KalmanError::NoConvergence {
            iterations: e.iterations,
            change_k2: e.change_k2,
        }
    }
}

/// Solve the predictor Riccati equation for `model` measured at the air node.
pub fn steady_state_predictor(
    model: &DiscreteModel,
    noise: &NoiseAssumptions,
) -> Result<SteadyStatePredictor, KalmanError> {
    noise.check()?;
    model.check().map_err(KalmanError::Model)?;
    let q = noise.process_noise_k2(model.n_states());
    let solution = solve_predictor_riccati(model, &q, noise.measurement_std_k.powi(2))?;
    Ok(SteadyStatePredictor {
        p_k2: solution.p_k2,
        gain: solution.gain,
        iterations: solution.iterations,
    })
}

/// The artifact's estimator: the steady-state predictor gain and the noise it assumes.
pub fn steady_state_estimator(model: &DiscreteModel, noise: &NoiseAssumptions) -> Result<Estimator, KalmanError> {
    let pred = steady_state_predictor(model, noise)?;
    Ok(Estimator {
        gain: pred.gain,
        process_noise_k2: noise.process_noise_k2(model.n_states()),
        measurement_noise_k2: noise.measurement_std_k.powi(2),
    })
}

/// A − L cᵀ, the predictor's error dynamics.
pub fn error_dynamics(model: &DiscreteModel, gain: &[f64]) -> Vec<Vec<f64>> {
    let mut m = model.a.clone();
    for (i, row) in m.iter_mut().enumerate() {
        row[AIR] -= gain[i];
    }
    m
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops mirror the matrix formulas
mod tests {
    use super::*;
    use crate::discretize::{greenhouse_model, spectral_radius};
    use crate::rc::NodeResolution;
    use crate::spec::default_spec_path;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn model() -> DiscreteModel {
        greenhouse_model(&default_spec_path(), NodeResolution::PerElement)
            .unwrap()
            .discrete
    }

    fn mat_mul(a: &[Vec<f64>], b: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let (n, m, k) = (a.len(), b[0].len(), b.len());
        (0..n)
            .map(|i| (0..m).map(|j| (0..k).map(|l| a[i][l] * b[l][j]).sum()).collect())
            .collect()
    }

    fn transpose(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
        (0..a[0].len()).map(|j| a.iter().map(|row| row[j]).collect()).collect()
    }

    fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
        // Box–Muller; 1 − U keeps the log argument in (0, 1].
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Steady-state error covariance of the predictor with gain `l`:
    /// Σ = (A − L cᵀ) Σ (A − L cᵀ)ᵀ + Q + L r Lᵀ, by fixed-point iteration.
    fn error_covariance(model: &DiscreteModel, l: &[f64], noise: &NoiseAssumptions) -> Vec<Vec<f64>> {
        let n = model.n_states();
        let f = error_dynamics(model, l);
        let f_t = transpose(&f);
        let q = noise.process_noise_k2(n);
        let r = noise.measurement_std_k.powi(2);
        let mut s = vec![vec![0.0; n]; n];
        for _ in 0..20_000 {
            let mut next = mat_mul(&mat_mul(&f, &s), &f_t);
            for i in 0..n {
                for j in 0..n {
                    next[i][j] += l[i] * l[j] * r;
                }
                next[i][i] += q[i];
            }
            s = next;
        }
        s
    }

    #[test]
    fn predictor_error_dynamics_are_stable() {
        let m = model();
        let pred = steady_state_predictor(&m, &NoiseAssumptions::default()).unwrap();
        let rho = spectral_radius(&error_dynamics(&m, &pred.gain)).unwrap();
        assert!(rho < 1.0, "spectral radius of A − L c' = {rho}");
        assert!(
            rho < spectral_radius(&m.a).unwrap(),
            "the measurement should speed up the slowest mode"
        );
        assert!(pred.gain[AIR] > 0.0 && pred.gain[AIR] < 1.5, "L = {:?}", pred.gain);
    }

    #[test]
    fn riccati_solution_is_a_fixed_point_and_the_gain_is_optimal() {
        let m = model();
        let noise = NoiseAssumptions::default();
        let pred = steady_state_predictor(&m, &noise).unwrap();
        // An independent formulation: the Lyapunov covariance of the error
        // dynamics with this gain must equal P (Anderson & Moore, ch. 4).
        let sigma = error_covariance(&m, &pred.gain, &noise);
        for i in 0..4 {
            for j in 0..4 {
                assert!(
                    (sigma[i][j] - pred.p_k2[i][j]).abs() < 1e-9,
                    "Σ[{i}][{j}] = {} vs P = {}",
                    sigma[i][j],
                    pred.p_k2[i][j]
                );
            }
        }
        // Any other gain predicts the air worse.
        for (k, delta) in [(0, 0.05), (0, -0.05), (1, 0.02), (2, -0.05), (3, 0.05)] {
            let mut l = pred.gain.clone();
            l[k] += delta;
            let worse = error_covariance(&m, &l, &noise);
            let tr = |s: &Vec<Vec<f64>>| (0..4).map(|i| s[i][i]).sum::<f64>();
            assert!(
                tr(&worse) > tr(&pred.p_k2),
                "perturbing L[{k}] by {delta} did not increase the error"
            );
        }
    }

    #[test]
    fn noiseless_estimate_converges_from_a_wrong_start() {
        let m = model();
        let l = steady_state_estimator(&m, &NoiseAssumptions::default()).unwrap().gain;
        let mut x = vec![20.0, 18.0, 5.0, 5.0];
        let mut xh = vec![25.0, 12.0, 10.0, 0.0];
        for hour in 0..200 {
            let v = [
                200.0 * (hour as f64 * 0.26).sin().max(0.0),
                2.0 + 3.0 * (hour as f64 * 0.26).cos(),
                18.0,
            ];
            let u = 50_000.0;
            let y = x[AIR];
            let innovation = y - xh[AIR];
            xh = m.step(&xh, u, &v);
            for i in 0..4 {
                xh[i] += l[i] * innovation;
            }
            x = m.step(&x, u, &v);
        }
        for i in 0..4 {
            assert!((x[i] - xh[i]).abs() < 1e-6, "node {i}: {} vs {}", x[i], xh[i]);
        }
    }

    #[test]
    fn noisy_run_converges_and_matches_predicted_covariance() {
        let m = model();
        let noise = NoiseAssumptions::default();
        let pred = steady_state_predictor(&m, &noise).unwrap();
        let q_std: Vec<f64> = noise.process_noise_k2(4).iter().map(|v| v.sqrt()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(20_251_214);
        let mut x = vec![22.0, 18.0, 0.0, 0.0];
        let mut xh = vec![15.0, 10.0, 8.0, 8.0];
        let (burn_in, hours) = (200, 20_200);
        let mut sq = 0.0;
        let mut first_err = 0.0;
        for hour in 0..hours {
            let v = [0.0, -5.0 + 5.0 * (hour as f64 * 0.26).sin(), 18.0];
            let u = 80_000.0;
            let y = x[AIR] + noise.measurement_std_k * gaussian(&mut rng);
            let innovation = y - xh[AIR];
            if hour == 0 {
                first_err = (x[AIR] - xh[AIR]).abs();
            }
            xh = m.step(&xh, u, &v);
            for i in 0..4 {
                xh[i] += pred.gain[i] * innovation;
            }
            x = m.step(&x, u, &v);
            for i in 0..4 {
                x[i] += q_std[i] * gaussian(&mut rng);
            }
            if hour >= burn_in {
                sq += (x[AIR] - xh[AIR]).powi(2);
            }
        }
        let mse = sq / (hours - burn_in) as f64;
        assert!(first_err > 5.0);
        // 20 000 correlated samples: the empirical mean square is within 15 % of P_air,air.
        let p00 = pred.p_k2[AIR][AIR];
        assert!((mse / p00 - 1.0).abs() < 0.15, "empirical {mse} vs predicted {p00}");
    }

    #[test]
    fn refuses_non_positive_noise() {
        let m = model();
        let bad = NoiseAssumptions {
            measurement_std_k: 0.0,
            ..NoiseAssumptions::default()
        };
        assert_eq!(
            steady_state_predictor(&m, &bad).unwrap_err(),
            KalmanError::BadNoise {
                field: "measurement_std_k",
                value: 0.0
            }
        );
        let bad = NoiseAssumptions {
            process_std_air_k: f64::NAN,
            ..NoiseAssumptions::default()
        };
        assert!(steady_state_predictor(&m, &bad)
            .unwrap_err()
            .to_string()
            .contains("process_std_air_k"));
    }
}
