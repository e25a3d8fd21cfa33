use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::*;

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Correlated, skewed 5-lead errors: an AR(1)-like ambient error.
fn ambient_like(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            let mut e = 0.8 * rng.sample::<f64, _>(StandardNormal);
            (0..5)
                .map(|_| {
                    e = 0.9 * e + 0.6 * rng.sample::<f64, _>(StandardNormal) + 0.3 * uniform(rng).powi(3);
                    e
                })
                .collect()
        })
        .collect()
}

/// Solar-like errors: a third of the samples are night (exactly zero), the
/// rest have zero leads after sunset and heavy-tailed errors by day.
fn solar_like(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            let night = uniform(rng) < 0.35;
            let dark_from = if night { 0 } else { 2 + (rng.next_u64() % 4) as usize };
            (0..5)
                .map(|k| {
                    if k >= dark_from {
                        0.0
                    } else {
                        120.0 * rng.sample::<f64, _>(StandardNormal) * (1.0 + uniform(rng))
                    }
                })
                .collect()
        })
        .collect()
}

fn random_cloud(rng: &mut ChaCha8Rng, n: usize, d: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| (0..d).map(|_| 3.0 * uniform(rng) - 1.0).collect())
        .collect()
}

fn compare_with_clarabel(samples: &[Vec<f64>], nu: f64) {
    let q = wgik::whitening(samples).unwrap();
    let z: Vec<Vec<f64>> = samples.iter().map(|u| wgik::apply(&q, u)).collect();
    let l = wgik::offsets(&z);
    let n = samples.len();
    let dist = wgik::distance_matrix(&z);
    let c_box = 1.0 / (n as f64 * nu);
    let smo = smo::solve(&dist, n, c_box, SmoSettings::default()).unwrap();
    let qp = reference::solve_with_clarabel(&dist, n, c_box, l.iter().sum()).unwrap();
    let rel = (smo.objective - qp.objective).abs() / qp.objective.abs().max(1.0);
    assert!(
        rel <= 1e-6,
        "N = {n}: SMO {} vs clarabel {} (rel {rel:e})",
        smo.objective,
        qp.objective
    );
    // SMO is feasible exactly (clarabel only to its tolerance).
    let sum: f64 = smo.alpha.iter().sum();
    assert!((sum - 1.0).abs() < 1e-12, "Σα = {sum}");
    assert!(smo.alpha.iter().all(|&a| (0.0..=c_box).contains(&a)));
    // The optimum is not the start: the solver did work.
    assert!(smo.iterations > 0);
}

#[test]
fn smo_matches_clarabel_on_random_data() {
    let mut rng = ChaCha8Rng::seed_from_u64(2017);
    for &(n, d, nu) in &[(30, 2, 0.1), (30, 5, 0.05), (60, 5, 0.05), (60, 3, 0.2)] {
        compare_with_clarabel(&random_cloud(&mut rng, n, d), nu);
    }
}

#[test]
fn smo_matches_clarabel_on_forecast_error_like_data() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for &n in &[30, 60] {
        compare_with_clarabel(&ambient_like(&mut rng, n), 0.05);
        compare_with_clarabel(&solar_like(&mut rng, n), 0.05);
    }
}

#[test]
fn support_vector_classes_follow_the_nu_property() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for samples in [ambient_like(&mut rng, 200), solar_like(&mut rng, 200)] {
        let nu = 0.05;
        let m = fit_svc(&samples, nu, SmoSettings::default()).unwrap();
        let n_nu = m.n_train as f64 * nu;
        // Σα = 1 with α ≤ 1/(Nν): at least Nν SVs, at most Nν at the bound.
        assert!(m.n_sv() as f64 >= n_nu - 1e-9, "n_sv {} < Nν {n_nu}", m.n_sv());
        assert!(
            m.n_outliers as f64 <= n_nu + 1e-9,
            "outliers {} > Nν {n_nu}",
            m.n_outliers
        );
        assert_eq!(m.n_sv(), m.n_bsv + m.n_outliers);
        let sum: f64 = m.alpha.iter().sum();
        assert!((sum - 1.0).abs() < 1e-9);
        // KKT: f ≤ θ_train inside, = θ_train on boundary SVs, ≥ θ_train on outliers.
        let c_box = 1.0 / n_nu;
        let slack = 1e-6 * m.theta_train.max(1.0);
        for (i, u) in samples.iter().enumerate() {
            let f = m.score(u);
            match m.sv_index.binary_search(&i) {
                Err(_) => assert!(
                    f <= m.theta_train + slack,
                    "inside sample {i}: f {f} > θ {}",
                    m.theta_train
                ),
                Ok(k) if m.alpha[k] < c_box * (1.0 - ALPHA_TOL) => {
                    assert!(
                        (f - m.theta_train).abs() <= slack,
                        "boundary SV {i}: f {f} vs θ {}",
                        m.theta_train
                    )
                }
                Ok(_) => assert!(f >= m.theta_train - slack, "outlier {i}: f {f} < θ {}", m.theta_train),
            }
        }
    }
}

#[test]
fn score_of_a_problem_solved_by_hand() {
    // Three samples at 0 and one at 4: mean 1, variance (1 + 1 + 1 + 9)/3 = 4
    // (divisor N − 1), so Q = Σ^{-1/2} = 1/2. With K_ii constant and Σα = 1
    // the dual maximises Σ_ij α_i α_j q|x_i − x_j| = 8 q a (1 − a), a the
    // weight of the far sample, increasing up to the box C = 1/(Nν) = 1/2:
    // a = 1/2, the other 1/2 on the point 0. So f(u) = ¼(|u| + |u − 4|).
    let samples: Vec<Vec<f64>> = [0.0, 0.0, 0.0, 4.0].iter().map(|&v| vec![v]).collect();
    let m = fit_svc(&samples, 0.5, SmoSettings::default()).unwrap();
    assert!((m.q[0][0] - 0.5).abs() < 1e-12, "Q = {:?}", m.q);
    for (u, f) in [(1.0, 1.0), (2.0, 1.0), (6.0, 2.0), (-2.0, 2.0), (4.0, 1.0)] {
        assert!(
            (m.score(&[u]) - f).abs() < 1e-9,
            "f({u}) = {}, by hand {f}",
            m.score(&[u])
        );
    }
    let far = m
        .sv_index
        .iter()
        .position(|&i| i == 3)
        .expect("the far sample is an SV");
    assert!((m.alpha[far] - 0.5).abs() < 1e-9, "{:?}", m.alpha);
}

#[test]
fn bad_nu_is_refused() {
    let samples = vec![vec![0.0], vec![1.0]];
    assert!(matches!(
        fit_svc(&samples, 0.0, SmoSettings::default()),
        Err(SvcError::BadNu { .. })
    ));
    assert!(matches!(
        fit_svc(&samples, 1.5, SmoSettings::default()),
        Err(SvcError::BadNu { .. })
    ));
}
