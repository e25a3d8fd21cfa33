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
//! temperature sensor of std 0.2 K. A pipe rail's water sensor has std
//! 0.5 K (a contact sensor on the tube, and the mean of supply and return
//! standing for the whole rail's water).
//!
//! Several measured nodes ([`steady_state_predictor_measuring`]: the
//! identification of a pipe-heated greenhouse measures the air and the
//! water) give the same predictor with C the rows e_i of the measured
//! nodes and R = diag(r_i):
//!
//!   P = A P Aᵀ + Q − A P Cᵀ S⁻¹ C P Aᵀ,  S = C P Cᵀ + R,  L = A P Cᵀ S⁻¹,
//!
//! iterated from P = Q with the same stopping rule. S is the steady
//! covariance of the innovations y − C x̂.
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
    /// Pipe-water temperature measurement noise std [K] (predictors that
    /// measure the water, [`steady_state_predictor_measuring`]).
    pub pipe_measurement_std_k: f64,
}

impl Default for NoiseAssumptions {
    fn default() -> Self {
        NoiseAssumptions {
            process_std_air_k: 0.3,
            process_std_other_k: 0.1,
            measurement_std_k: 0.2,
            pipe_measurement_std_k: 0.5,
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
            ("pipe_measurement_std_k", self.pipe_measurement_std_k),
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

/// The steady-state predictor of a model measured at several nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuringPredictor {
    /// The measured nodes, in the order of the gain's columns.
    pub measured: Vec<usize>,
    /// Steady-state one-step prediction error covariance [K²], n × n.
    pub p_k2: Vec<Vec<f64>>,
    /// L, n × m: the correction of node i per K of innovation of measured node j.
    pub gain: Vec<Vec<f64>>,
    /// S = C P Cᵀ + R [K²], m × m: the covariance of the innovations.
    pub innovation_k2: Vec<Vec<f64>>,
    pub iterations: usize,
}

/// Inverse of a small symmetric positive definite matrix (Gauss–Jordan).
fn spd_inverse(m: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = m.len();
    let mut a: Vec<Vec<f64>> = m
        .iter()
        .enumerate()
        .map(|(i, row)| {
            let mut r = row.clone();
            r.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
            r
        })
        .collect();
    for col in 0..n {
        let pivot = a[col][col];
        for v in a[col].iter_mut() {
            *v /= pivot;
        }
        let pivot_row = a[col].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col];
                for (v, p) in row.iter_mut().zip(&pivot_row) {
                    *v -= f * p;
                }
            }
        }
    }
    a.into_iter().map(|row| row[n..].to_vec()).collect()
}

/// A P Cᵀ S⁻¹ and S for the measured nodes `c` with sensor variances `r`.
fn measuring_gain(a: &[Vec<f64>], p: &[Vec<f64>], c: &[usize], r: &[f64]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let n = a.len();
    // A P Cᵀ: n × m.
    let apc: Vec<Vec<f64>> = (0..n)
        .map(|i| c.iter().map(|&j| (0..n).map(|l| a[i][l] * p[l][j]).sum()).collect())
        .collect();
    let s: Vec<Vec<f64>> = c
        .iter()
        .enumerate()
        .map(|(x, &i)| {
            c.iter()
                .enumerate()
                .map(|(y, &j)| p[i][j] + if x == y { r[x] } else { 0.0 })
                .collect()
        })
        .collect();
    let s_inv = spd_inverse(&s);
    let gain = apc
        .iter()
        .map(|row| {
            (0..c.len())
                .map(|y| (0..c.len()).map(|x| row[x] * s_inv[x][y]).sum())
                .collect()
        })
        .collect();
    (gain, s)
}

/// One step of the Riccati iteration, symmetrised: A P Aᵀ − L (A P Cᵀ)ᵀ + Q,
/// with L S Lᵀ = A P Cᵀ S⁻¹ C P Aᵀ.
#[allow(clippy::needless_range_loop)] // index loops mirror the matrix formula
fn riccati_step(a: &[Vec<f64>], p: &[Vec<f64>], q: &[f64], c: &[usize], r: &[f64]) -> Vec<Vec<f64>> {
    let n = a.len();
    let (gain, _) = measuring_gain(a, p, c, r);
    let ap: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| (0..n).map(|l| a[i][l] * p[l][j]).sum()).collect())
        .collect();
    let mut next = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            let apa: f64 = (0..n).map(|l| ap[i][l] * a[j][l]).sum();
            let lcpa: f64 = c.iter().enumerate().map(|(x, &m)| gain[i][x] * ap[j][m]).sum();
            next[i][j] = apa - lcpa + if i == j { q[i] } else { 0.0 };
        }
    }
    for i in 0..n {
        for j in 0..i {
            let m = 0.5 * (next[i][j] + next[j][i]);
            next[i][j] = m;
            next[j][i] = m;
        }
    }
    next
}

/// Solve the predictor Riccati equation for `model` measured at the nodes
/// `measured` = (node, sensor std [K]), with the process noise of `noise`.
pub fn steady_state_predictor_measuring(
    model: &DiscreteModel,
    noise: &NoiseAssumptions,
    measured: &[(usize, f64)],
) -> Result<MeasuringPredictor, KalmanError> {
    noise.check()?;
    model.check().map_err(KalmanError::Model)?;
    let n = model.n_states();
    if measured.is_empty()
        || measured
            .iter()
            .any(|&(i, std)| i >= n || !(std.is_finite() && std > 0.0))
    {
        return Err(KalmanError::Model(format!(
            "measured nodes {measured:?}: each must be one of the {n} states with a sensor std above zero"
        )));
    }
    let c: Vec<usize> = measured.iter().map(|m| m.0).collect();
    let r: Vec<f64> = measured.iter().map(|m| m.1 * m.1).collect();
    let q = noise.process_noise_k2(n);
    let a = &model.a;
    let mut p: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if i == j { q[i] } else { 0.0 }).collect())
        .collect();
    let mut change = f64::INFINITY;
    for iteration in 1..=RICCATI_MAX_ITER {
        let next = riccati_step(a, &p, &q, &c, &r);
        if next.iter().flatten().any(|v| !v.is_finite()) {
            return Err(KalmanError::NoConvergence {
                iterations: iteration,
                change_k2: f64::INFINITY,
            });
        }
        change = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| (next[i][j] - p[i][j]).abs())
            .fold(0.0, f64::max);
        let scale = p.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        p = next;
        if change <= RICCATI_REL_TOL * scale {
            let (gain, innovation_k2) = measuring_gain(a, &p, &c, &r);
            return Ok(MeasuringPredictor {
                measured: c,
                p_k2: p,
                gain,
                innovation_k2,
                iterations: iteration,
            });
        }
    }
    Err(KalmanError::NoConvergence {
        iterations: RICCATI_MAX_ITER,
        change_k2: change,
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
    use crate::discretize::{greenhouse_model, spectral_radius, to_mat, to_rows};
    use crate::rc::NodeResolution;
    use crate::spec::default_spec_path;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    fn model() -> DiscreteModel {
        greenhouse_model(&default_spec_path(), NodeResolution::PerElement)
            .unwrap()
            .discrete
    }

    /// F S Fᵀ.
    fn congruence(f: &[Vec<f64>], s: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let f = to_mat(f);
        to_rows((&f * to_mat(s) * f.transpose()).as_ref())
    }

    /// Steady-state error covariance of the predictor with gain `l`:
    /// Σ = (A − L cᵀ) Σ (A − L cᵀ)ᵀ + Q + L r Lᵀ, by fixed-point iteration.
    fn error_covariance(model: &DiscreteModel, l: &[f64], noise: &NoiseAssumptions) -> Vec<Vec<f64>> {
        let n = model.n_states();
        let f = error_dynamics(model, l);
        let q = noise.process_noise_k2(n);
        let r = noise.measurement_std_k.powi(2);
        let mut s = vec![vec![0.0; n]; n];
        for _ in 0..20_000 {
            let mut next = congruence(&f, &s);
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
            let y = x[AIR] + noise.measurement_std_k * rng.sample::<f64, _>(StandardNormal);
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
                x[i] += q_std[i] * rng.sample::<f64, _>(StandardNormal);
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
    fn measuring_the_air_alone_is_the_controllers_predictor() {
        let m = model();
        let noise = NoiseAssumptions::default();
        let one = steady_state_predictor(&m, &noise).unwrap();
        let many = steady_state_predictor_measuring(&m, &noise, &[(AIR, noise.measurement_std_k)]).unwrap();
        for i in 0..4 {
            assert!(
                (one.gain[i] - many.gain[i][0]).abs() < 1e-9,
                "{:?} vs {:?}",
                one.gain,
                many.gain
            );
        }
        let s = many.innovation_k2[0][0];
        assert!((s - (one.p_k2[AIR][AIR] + 0.04)).abs() < 1e-9, "{s}");
    }

    #[test]
    fn measuring_air_and_pipe_water_is_a_fixed_point_and_beats_the_air_alone() {
        let path = default_spec_path().with_file_name("greenhouse-pipes.toml");
        let m = greenhouse_model(&path, NodeResolution::PerElement).unwrap().discrete;
        let n = m.n_states();
        let pipe = m.states.iter().position(|s| s == "pipe").unwrap();
        let noise = NoiseAssumptions::default();
        let measured = [(AIR, noise.measurement_std_k), (pipe, noise.pipe_measurement_std_k)];
        let pred = steady_state_predictor_measuring(&m, &noise, &measured).unwrap();
        // The error covariance of the predictor with this gain, by fixed-point
        // iteration of Σ = F Σ Fᵀ + Q + L R Lᵀ, F = A − L C, equals P.
        let mut f = m.a.clone();
        for (i, row) in f.iter_mut().enumerate() {
            row[AIR] -= pred.gain[i][0];
            row[pipe] -= pred.gain[i][1];
        }
        assert!(spectral_radius(&f).unwrap() < 1.0);
        let q = noise.process_noise_k2(n);
        let r = [0.04, 0.25];
        let mut sigma = vec![vec![0.0; n]; n];
        for _ in 0..5_000 {
            let mut next = congruence(&f, &sigma);
            for i in 0..n {
                for j in 0..n {
                    next[i][j] += (0..2).map(|k| pred.gain[i][k] * pred.gain[j][k] * r[k]).sum::<f64>();
                }
                next[i][i] += q[i];
            }
            sigma = next;
        }
        for i in 0..n {
            for j in 0..n {
                assert!((sigma[i][j] - pred.p_k2[i][j]).abs() < 1e-9, "Σ[{i}][{j}]");
            }
        }
        // S = C P Cᵀ + R, and the water's reading sharpens every node's prediction.
        assert!((pred.innovation_k2[1][1] - (pred.p_k2[pipe][pipe] + 0.25)).abs() < 1e-12);
        assert!((pred.innovation_k2[0][1] - pred.p_k2[AIR][pipe]).abs() < 1e-12);
        let air_only = steady_state_predictor(&m, &noise).unwrap();
        for i in 0..n {
            assert!(pred.p_k2[i][i] <= air_only.p_k2[i][i] + 1e-12, "node {i}");
        }
        // Measured: 0.0224 against 0.0249 K² (the water's process noise, 0.01 K², dominates).
        assert!(pred.p_k2[pipe][pipe] < 0.95 * air_only.p_k2[pipe][pipe]);
        let bad = steady_state_predictor_measuring(&m, &noise, &[(n, 0.1)]).unwrap_err();
        assert!(bad.to_string().contains("measured nodes"), "{bad}");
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
