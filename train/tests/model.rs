//! The greenhouse model end to end: the matrix exponential against
//! independent references, the exact discretization against the continuous
//! physics (steady state, energy balance, bounds), hand calculations from
//! the figures of ARCHITECTURE §2.1, and the `ddrmpc-train model` command.

// Index loops mirror the matrix formulas they check.
#![allow(clippy::needless_range_loop)]

use std::num::NonZeroUsize;

use ddrmpc_train::discretize::{
    discretize, expm, greenhouse_model, spectral_radius, to_mat, zoh, GreenhouseModel, DT_S,
};
use ddrmpc_train::rc::{Endpoint, NodeResolution, IN_AMBIENT, IN_GROUND, IN_HEATING, IN_SOLAR};
use ddrmpc_train::spec::default_spec_path;
use faer::{Mat, MatRef};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn default_model() -> GreenhouseModel {
    greenhouse_model(&default_spec_path(), NodeResolution::PerElement).unwrap()
}

fn plant_model(n: usize) -> GreenhouseModel {
    greenhouse_model(
        &default_spec_path(),
        NodeResolution::PerLayer(NonZeroUsize::new(n).unwrap()),
    )
    .unwrap()
}

fn max_abs(m: MatRef<'_, f64>) -> f64 {
    let mut out = 0.0f64;
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out = out.max(m[(i, j)].abs());
        }
    }
    out
}

fn rel_diff(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    let d = Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] - b[(i, j)]);
    max_abs(d.as_ref()) / max_abs(b)
}

fn naive_mul(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), b.ncols(), |i, j| {
        (0..a.ncols()).map(|k| a[(i, k)] * b[(k, j)]).sum()
    })
}

/// Reference e^A: Taylor series on A / 2^k with ‖A / 2^k‖_∞ ≤ 1/2, summed
/// until the terms stop mattering, then squared k times (no Padé, no solve).
fn expm_taylor(a: &Mat<f64>) -> Mat<f64> {
    let n = a.nrows();
    let norm = (0..n)
        .map(|i| (0..n).map(|j| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let k = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scaled = Mat::from_fn(n, n, |i, j| a[(i, j)] * 0.5f64.powi(k));
    let mut sum = Mat::<f64>::identity(n, n);
    let mut term = Mat::<f64>::identity(n, n);
    for m in 1..60 {
        term = naive_mul(&term, &scaled);
        term = Mat::from_fn(n, n, |i, j| term[(i, j)] / m as f64);
        sum = Mat::from_fn(n, n, |i, j| sum[(i, j)] + term[(i, j)]);
        if max_abs(term.as_ref()) < 1e-20 {
            break;
        }
    }
    for _ in 0..k {
        sum = naive_mul(&sum, &sum);
    }
    sum
}

#[test]
fn expm_matches_scaled_taylor_on_random_stable_matrices() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for &n in &[2usize, 3, 5, 8] {
        for trial in 0..6 {
            // Entries in [−1, 1], shifted left past the Gershgorin discs so
            // every eigenvalue has a negative real part, then scaled to norms
            // from about 0.05 to 10 to exercise both sides of θ_13.
            let m = Mat::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let shift = (0..n)
                .map(|i| (0..n).map(|j| f64::abs(m[(i, j)])).sum::<f64>())
                .fold(0.0, f64::max)
                + 0.1;
            let scale = [0.02, 0.2, 0.7, 1.5, 2.5, 4.0][trial] / (1.0 + shift / n as f64);
            let a = Mat::from_fn(n, n, |i, j| scale * (m[(i, j)] - if i == j { shift } else { 0.0 }));
            let got = expm(a.as_ref());
            let want = expm_taylor(&a);
            let err = rel_diff(got.as_ref(), want.as_ref());
            assert!(err < 1e-12, "n = {n}, trial {trial}: relative error {err:e}");
        }
    }
}

#[test]
fn expm_of_diagonal_is_exp_of_entries() {
    let d = [-35.0, -4.5, -0.3, 0.0, 1e-9, 2.0, 9.0];
    let a = Mat::from_fn(d.len(), d.len(), |i, j| if i == j { d[i] } else { 0.0 });
    let e = expm(a.as_ref());
    for i in 0..d.len() {
        for j in 0..d.len() {
            if i == j {
                let want = d[i].exp();
                assert!(
                    (e[(i, i)] - want).abs() <= 1e-12 * want,
                    "e^{} = {} vs {want}",
                    d[i],
                    e[(i, i)]
                );
            } else {
                assert_eq!(e[(i, j)], 0.0);
            }
        }
    }
}

/// e^A of a 2×2 matrix: e^{μ} [cosh(δ) I + sinh(δ)/δ (A − μ I)], μ = tr/2,
/// δ² = ((a − d)/2)² + b c (cos/sin for δ² < 0).
fn expm_2x2(a: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let mu = 0.5 * (a[0][0] + a[1][1]);
    let d2 = (0.5 * (a[0][0] - a[1][1])).powi(2) + a[0][1] * a[1][0];
    let (ch, sh_over) = if d2 > 0.0 {
        let d = d2.sqrt();
        (d.cosh(), d.sinh() / d)
    } else if d2 < 0.0 {
        let d = (-d2).sqrt();
        (d.cos(), d.sin() / d)
    } else {
        (1.0, 1.0)
    };
    let e = mu.exp();
    [
        [e * (ch + sh_over * (a[0][0] - mu)), e * sh_over * a[0][1]],
        [e * sh_over * a[1][0], e * (ch + sh_over * (a[1][1] - mu))],
    ]
}

#[test]
fn expm_of_2x2_matches_closed_form() {
    for a in [
        [[-1.0, 0.5], [0.3, -2.0]],                                // real distinct eigenvalues
        [[-0.5, 2.0], [-3.0, -0.7]],                               // complex pair
        [[-12.0, 4.0], [6.0, -9.0]],                               // large norm: scaling and squaring
        [[-1.0 / 164.0 * 3600.0, 30.0], [0.01, -3600.0 / 1071.0]], // greenhouse-like stiffness
    ] {
        let m = Mat::from_fn(2, 2, |i, j| a[i][j]);
        let got = expm(m.as_ref());
        let want = expm_2x2(a);
        let want_m = Mat::from_fn(2, 2, |i, j| want[i][j]);
        let err = rel_diff(got.as_ref(), want_m.as_ref());
        assert!(err < 1e-12, "{a:?}: relative error {err:e}");
    }
}

#[test]
fn greenhouse_discretization_matches_taylor_reference() {
    let m = default_model();
    let n = m.continuous.n_states();
    let aug = Mat::from_fn(n + 4, n + 4, |i, j| {
        if i >= n {
            0.0
        } else if j < n {
            m.continuous.a_c[i][j] * DT_S
        } else {
            m.continuous.b_c[i][j - n] * DT_S
        }
    });
    let want = expm_taylor(&aug);
    let a = to_mat(&m.discrete.a);
    assert!(rel_diff(a.as_ref(), want.submatrix(0, 0, n, n)) < 1e-12);
    for i in 0..n {
        let bu = want[(i, n + IN_HEATING)];
        assert!(
            (m.discrete.b_u[i] - bu).abs() <= 1e-12 * bu.abs().max(1e-30),
            "b_u[{i}]"
        );
        for (col, input) in [(0, IN_SOLAR), (1, IN_AMBIENT), (2, IN_GROUND)] {
            let w = want[(i, n + input)];
            assert!(
                (m.discrete.b_v[i][col] - w).abs() <= 1e-11 * w.abs().max(1e-12),
                "b_v[{i}][{col}]"
            );
        }
        assert_eq!(
            m.discrete.b_w[i],
            vec![m.discrete.b_v[i][1], m.discrete.b_v[i][0]],
            "b_w = (ambient, solar)"
        );
    }
}

#[test]
fn two_steps_equal_one_double_step() {
    for model in [default_model(), plant_model(3)] {
        let c = &model.continuous;
        let (a2, b2) = zoh(to_mat(&c.a_c).as_ref(), to_mat(&c.b_c).as_ref(), 2.0 * DT_S);
        let a = to_mat(&model.discrete.a);
        let aa = &a * &a;
        assert!(rel_diff(aa.as_ref(), a2.as_ref()) < 1e-12, "A·A vs A(2Δt)");
        // B(2Δt) = A B + B for inputs held over both hours.
        let (_, b) = zoh(to_mat(&c.a_c).as_ref(), to_mat(&c.b_c).as_ref(), DT_S);
        let ab_b = &a * &b + &b;
        for j in 0..4 {
            let col = |m: &Mat<f64>| Mat::from_fn(m.nrows(), 1, |i, _| m[(i, j)]);
            assert!(rel_diff(col(&ab_b).as_ref(), col(&b2).as_ref()) < 1e-12, "B column {j}");
        }
    }
}

#[test]
fn discrete_steady_state_equals_continuous() {
    for model in [default_model(), plant_model(3)] {
        let d = &model.discrete;
        let n = d.n_states();
        for (u, v) in [
            (0.0, [0.0, -5.0, 18.0]),
            (105_000.0, [0.0, -5.0, 18.0]),
            (20_000.0, [650.0, 12.0, 18.0]),
        ] {
            let cont = model.continuous.steady_state(&[u, v[0], v[1], v[2]]);
            // (I − A) x = B_u u + B_v v.
            let i_a = Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 } - d.a[i][j]);
            let rhs = Mat::from_fn(n, 1, |i, _| {
                d.b_u[i] * u + (0..3).map(|k| d.b_v[i][k] * v[k]).sum::<f64>()
            });
            let x = {
                use faer::prelude::Solve;
                i_a.partial_piv_lu().solve(&rhs)
            };
            for i in 0..n {
                assert!(
                    (x[(i, 0)] - cont[i]).abs() < 1e-9 * cont[i].abs().max(1.0),
                    "{}: {} vs {}",
                    d.states[i],
                    x[(i, 0)],
                    cont[i]
                );
            }
            // And the discrete model stays there.
            let next = d.step(&cont, u, &v);
            for i in 0..n {
                assert!((next[i] - cont[i]).abs() < 1e-9 * cont[i].abs().max(1.0));
            }
        }
    }
}

#[test]
fn unheated_dark_greenhouse_settles_between_ambient_and_ground() {
    for model in [default_model(), plant_model(2)] {
        let d = &model.discrete;
        let n = d.n_states();
        for ambient_c in [-10.0f64, 5.0, 18.0, 30.0] {
            let v = [0.0, ambient_c, 18.0];
            let (lo, hi) = (ambient_c.min(18.0), ambient_c.max(18.0));
            let mut x: Vec<f64> = (0..n).map(|i| [40.0, -20.0, 35.0, 0.0][i % 4]).collect();
            for _ in 0..2000 {
                x = d.step(&x, 0.0, &v);
            }
            for i in 0..n {
                assert!(
                    x[i] >= lo - 1e-9 && x[i] <= hi + 1e-9,
                    "{} = {} outside [{lo}, {hi}]",
                    d.states[i],
                    x[i]
                );
            }
            let ss = model.continuous.steady_state(&[0.0, 0.0, ambient_c, 18.0]);
            for i in 0..n {
                assert!(
                    (x[i] - ss[i]).abs() < 1e-8,
                    "{} has not settled: {} vs {}",
                    d.states[i],
                    x[i],
                    ss[i]
                );
            }
        }
    }
}

/// Over one hour with u, v held: Σ C_i Δx_i must equal the heat that
/// crossed the boundary, Δt (u + Σ solar gains) + Σ_boundary links g ∫(T_b − x_i) dt,
/// with ∫ x dt computed exactly from exp of [[A_cΔt, B_cΔt, 0], [0, 0, 0], [I, 0, 0]].
fn energy_balance_residual(model: &GreenhouseModel, x0: &[f64], input: [f64; 4]) -> f64 {
    let c = &model.continuous;
    let n = c.n_states();
    let size = 2 * n + 4;
    let aug = Mat::from_fn(size, size, |i, j| {
        if i < n && j < n {
            c.a_c[i][j] * DT_S
        } else if i < n && j < n + 4 {
            c.b_c[i][j - n] * DT_S
        } else if i >= n + 4 && j == i - n - 4 {
            1.0
        } else {
            0.0
        }
    });
    let e = expm(aug.as_ref());
    let z0: Vec<f64> = x0
        .iter()
        .copied()
        .chain(input)
        .chain(std::iter::repeat_n(0.0, n))
        .collect();
    let z1: Vec<f64> = (0..size).map(|i| (0..size).map(|j| e[(i, j)] * z0[j]).sum()).collect();
    let x1 = &z1[..n];
    // ξ(1) = mean of x over the step (time scaled by Δt).
    let mean_x = &z1[n + 4..];

    // The one-step state also matches the controller's discrete model.
    let x1_model = model.discrete.step(
        x0,
        input[IN_HEATING],
        &[input[IN_SOLAR], input[IN_AMBIENT], input[IN_GROUND]],
    );
    for i in 0..n {
        assert!((x1[i] - x1_model[i]).abs() < 1e-10 * x1[i].abs().max(1.0));
    }

    let net = &model.network;
    let stored: f64 = (0..n).map(|i| net.capacities_j_per_k[i] * (x1[i] - x0[i])).sum();
    let mut flows = vec![
        DT_S * input[IN_HEATING] * net.heater_share.iter().sum::<f64>(),
        DT_S * input[IN_SOLAR] * net.solar_gain_m2.iter().sum::<f64>(),
    ];
    for link in &net.links {
        let boundary = match link.to {
            Endpoint::Ambient => input[IN_AMBIENT],
            Endpoint::Ground => input[IN_GROUND],
            Endpoint::Node(_) => continue,
        };
        flows.push(DT_S * link.conductance_w_per_k * (boundary - mean_x[link.from]));
    }
    let total: f64 = flows.iter().sum();
    let scale = flows.iter().map(|f| f.abs()).sum::<f64>().max(stored.abs());
    (stored - total).abs() / scale
}

#[test]
fn one_step_energy_balance_closes() {
    for model in [default_model(), plant_model(3)] {
        let n = model.continuous.n_states();
        for (x0_pattern, input) in [
            ([20.0, 18.0, 5.0, 2.0], [150_000.0, 0.0, -5.0, 18.0]),
            ([25.0, 19.0, 10.0, 9.0], [0.0, 700.0, 15.0, 18.0]),
            ([12.0, 16.0, -3.0, -4.0], [300_000.0, 120.0, -15.0, 18.0]),
        ] {
            let x0: Vec<f64> = (0..n)
                .map(|i| x0_pattern[if i == 0 { 0 } else { 1 + (i - 1) * 3 / (n - 1) }])
                .collect();
            let r = energy_balance_residual(&model, &x0, input);
            assert!(r < 1e-9, "{} states: relative energy residual {r:e}", n);
        }
    }
}

#[test]
fn discrete_model_is_stable() {
    for model in [default_model(), plant_model(3)] {
        let rho = spectral_radius(&model.discrete.a).unwrap();
        assert!(rho > 0.0 && rho < 1.0, "spectral radius {rho}");
        // Every A entry is non-negative: heat diffusion preserves order.
        for row in &model.discrete.a {
            assert!(row.iter().all(|&v| v >= -1e-15));
        }
    }
}

#[test]
fn fine_plant_needs_the_same_steady_heating() {
    let coarse = default_model().continuous.steady_heating_w(25.0, 0.0, -5.0, 18.0);
    let fine = plant_model(3).continuous.steady_heating_w(25.0, 0.0, -5.0, 18.0);
    assert!((fine - coarse).abs() < 0.02 * coarse, "{fine} W vs {coarse} W");
    // Cross-check the load with the discrete model: holding u, air stays at 25 °C.
    let m = default_model();
    let mut x = m.continuous.steady_state(&[coarse, 0.0, -5.0, 18.0]);
    assert!((x[0] - 25.0).abs() < 1e-9);
    for _ in 0..48 {
        x = m.discrete.step(&x, coarse, &[0.0, -5.0, 18.0]);
    }
    assert!((x[0] - 25.0).abs() < 1e-8);
}

#[test]
fn ua_and_heating_load_match_hand_calculation() {
    let m = default_model();
    // ARCHITECTURE §2.1: U ≈ 3.0 W/m²K over 520 m² roof + 424 m² walls; infiltration
    // ρ c V · ACH / 3600 = 1.2 × 1006 × 2080 × 0.75 / 3600.
    let infiltration = 1.2 * 1006.0 * 2080.0 * 0.75 / 3600.0;
    let ua_hand = 3.0 * (520.0 + 424.0) + infiltration;
    let ua = m.network.ua_w_per_k();
    assert!((ua - ua_hand).abs() < 0.01 * ua_hand, "UA {ua} vs hand {ua_hand}");
    // Load at 25 °C / −5 °C: UA · 30 K plus the floor's loss to 18 °C ground
    // through R = 1/5 + 0.15/1.4 + 0.5 m²K/W (floor node is passive in steady state).
    let floor = 520.0 / (0.2 + 0.15 / 1.4 + 0.5);
    let load_hand = ua_hand * 30.0 + floor * 7.0;
    let load = m.continuous.steady_heating_w(25.0, 0.0, -5.0, 18.0);
    assert!(
        (load - load_hand).abs() < 0.01 * load_hand,
        "load {load} vs hand {load_hand}"
    );
    assert!(load < m.spec.heater.max_power_w);
}

#[test]
fn cover_is_fast_and_floor_slow() {
    let m = default_model();
    let tau = m.network.node_time_constants_s();
    assert_eq!(m.discrete.states, ["air", "floor", "roof", "wall"]);
    // Cover: minutes (why forward Euler at one hour would blow up); floor: many hours.
    assert!(tau[2] < 600.0 && tau[3] < 600.0, "{tau:?}");
    assert!(tau[1] > 10.0 * 3600.0, "{tau:?}");
    assert!(tau[0] > 600.0 && tau[0] < 3600.0, "{tau:?}");
    let d = discretize(&m.continuous, DT_S);
    assert_eq!(d, m.discrete);
}

mod cli {
    use super::*;
    use assert_cmd::Command;

    fn json(args: &[&str], dir: &std::path::Path) -> serde_json::Value {
        let out = Command::cargo_bin("ddrmpc-train")
            .unwrap()
            .current_dir(dir)
            .arg("model")
            .args(args)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    }

    #[test]
    fn model_json_has_the_contract_keys_from_any_directory() {
        let dir = tempfile::tempdir().unwrap();
        let v = json(&["--json"], dir.path());
        for key in [
            "states",
            "a",
            "b_u",
            "b_v",
            "b_w",
            "a_c",
            "b_c",
            "dt_s",
            "ua_w_per_k",
            "steady_heating_w",
            "node_time_constants_s",
            "spectral_radius",
        ] {
            assert!(v.get(key).is_some(), "missing key {key}");
        }
        let m = default_model();
        assert_eq!(v["states"], serde_json::json!(["air", "floor", "roof", "wall"]));
        assert_eq!(v["dt_s"], 3600.0);
        assert_eq!(v["a"].as_array().unwrap().len(), 4);
        assert_eq!(v["b_c"][0].as_array().unwrap().len(), 4);
        assert_eq!(v["b_w"][0].as_array().unwrap().len(), 2);
        let a00 = v["a"][0][0].as_f64().unwrap();
        assert_eq!(a00, m.discrete.a[0][0], "JSON round-trips f64 exactly");
        let ua = v["ua_w_per_k"].as_f64().unwrap();
        assert!((ua - m.network.ua_w_per_k()).abs() < 1e-9);
        let load = v["steady_heating_w"].as_f64().unwrap();
        assert!((load - m.continuous.steady_heating_w(25.0, 0.0, -5.0, 18.0)).abs() < 1e-6);
    }

    #[test]
    fn finer_plant_from_the_command_line() {
        let dir = tempfile::tempdir().unwrap();
        let v = json(&["--json", "--nodes-per-layer", "3"], dir.path());
        assert_eq!(v["states"].as_array().unwrap().len(), 10);
        assert_eq!(v["states"][1], "floor_1");
        let out = Command::cargo_bin("ddrmpc-train")
            .unwrap()
            .args(["model", "--nodes-per-layer", "0"])
            .output()
            .unwrap();
        assert!(!out.status.success());
    }

    #[test]
    fn text_report_names_the_figures() {
        let out = Command::cargo_bin("ddrmpc-train")
            .unwrap()
            .arg("model")
            .output()
            .unwrap();
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        for needle in ["UA", "steady heating", "spectral radius", "B_w", "time constants"] {
            assert!(text.contains(needle), "missing `{needle}` in\n{text}");
        }
    }

    #[test]
    fn bad_spec_is_refused_naming_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(default_spec_path())
            .unwrap()
            .replace("thickness_m = 0.15", "thickness_m = -0.15");
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = Command::cargo_bin("ddrmpc-train")
            .unwrap()
            .args(["model", "--spec"])
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("elements.floor.layers[0].thickness_m"), "{err}");
        assert!(err.contains("bad.toml"), "{err}");
    }
}
