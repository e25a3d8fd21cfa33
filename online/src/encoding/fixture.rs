//! A small, valid, self-consistent artifact for tests and examples: the
//! default greenhouse as a 4-node RC model (ARCHITECTURE §2 reference values),
//! SVC sets over Gaussian errors (ChaCha8 and rand_distr's `StandardNormal`),
//! θ calibrated as in ARCHITECTURE §4.2, and a steady-state Kalman gain. Not a
//! trained controller: `ddrmpc-train fit` makes those from real data.

use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::artifact::{
    Artifact, ClearSkySet, Cost, Estimator, InputFile, PrefixSet, Provenance, RegimeSet, Sets, SiteInfo, SolarRegimes,
    SvcSet, ValidArtifact, FORMAT_VERSION,
};
use crate::linalg::mat_mul;
use crate::model::DiscreteModel;
use crate::schedule::Schedule;
use crate::solar::SolarRegime;

use super::digest::{hex, sha256};

/// 2018-01-01T00:00:00Z, the first training hour of the example.
const TRAIN_START_UTC: i64 = 1_514_764_800;

/// [`example_artifact`], validated: what a controller or server is built from.
pub fn example_valid(horizon: usize) -> ValidArtifact {
    super::validate(example_artifact(horizon)).expect("the example artifact validates")
}

/// The example artifact with prediction horizon `horizon` (≥ 1).
pub fn example_artifact(horizon: usize) -> Artifact {
    assert!(horizon >= 1, "horizon must be at least 1");
    let model = greenhouse_model();
    let n_train = 200;
    let ambient_sigma: Vec<f64> = (0..horizon).map(|k| 0.8 + 0.15 * k as f64).collect();
    let solar_sigma: Vec<f64> = (0..horizon).map(|k| 40.0 + 5.0 * k as f64).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0001);
    let ambient = svc_set(&ambient_sigma, n_train, &mut rng);
    let solar = svc_set(&solar_sigma, n_train, &mut rng);
    let clear_sky_sigma: Vec<f64> = (0..horizon).map(|k| 0.2 + 0.02 * k as f64).collect();
    let solar_clear_sky = ClearSkySet {
        floor_w_m2: 50.0,
        set: svc_set(&clear_sky_sigma, n_train, &mut rng),
        scale: clear_sky_sigma.clone(),
    };
    let solar_regimes = example_regimes(&clear_sky_sigma, n_train, &mut rng);
    let process_noise_k2 = vec![0.05, 0.01, 0.2, 0.2];
    let measurement_noise_k2 = 0.01;
    let gain = crate::estimator::steady_state_gain(&model, &process_noise_k2, measurement_noise_k2);
    Artifact {
        format_version: FORMAT_VERSION,
        horizon,
        u_max_w: 300_000.0,
        model,
        schedule: Schedule {
            utc_offset_h: -5,
            ..Schedule::default()
        },
        site: SiteInfo {
            name: "New York (example)".into(),
            latitude_deg: 40.73,
            longitude_deg: -73.98,
            ground_c: 18.0,
        },
        cost: Cost {
            // 1e3 · u_max · Δt per K, in kWh (ARCHITECTURE §5).
            penalty_kwh_per_k: 1e3 * 300.0,
        },
        sets: Sets {
            ambient,
            solar,
            solar_clear_sky: Some(solar_clear_sky),
            solar_regimes: Some(solar_regimes),
        },
        rmpc_sigma: ambient_sigma.iter().chain(&solar_sigma).copied().collect(),
        estimator: Estimator {
            gain,
            process_noise_k2,
            measurement_noise_k2,
        },
        provenance: Provenance {
            tool: "ddrmpc-online example fixture".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            created_at_utc: "2018-04-01T00:00:00Z".into(),
            site_file: "data/sites/nyc.toml".into(),
            inputs: vec![InputFile {
                path: "none (synthetic example)".into(),
                sha256: hex(&sha256(b"")),
                bytes: 0,
            }],
            train_season: ["2018-01-01".into(), "2018-03-31".into()],
            seed: 1,
            settings: vec![("nu".into(), "0.05".into()), ("max_train".into(), n_train.to_string())],
        },
        post_processing: Some(example_post_processing(horizon)),
        model_residual: None,
        node_limit: None,
    }
}

/// Regimes: two with sets of their own, the clear one falling back.
fn example_regimes(clear_sky_sigma: &[f64], n_train: usize, rng: &mut ChaCha8Rng) -> SolarRegimes {
    let regime_set = |rng: &mut ChaCha8Rng| ClearSkySet {
        floor_w_m2: 50.0,
        set: svc_set(clear_sky_sigma, n_train, rng),
        scale: clear_sky_sigma.to_vec(),
    };
    SolarRegimes {
        sun_min_w_m2: 50.0,
        clear_index_min: 0.9,
        regimes: vec![
            RegimeSet {
                name: SolarRegime::Dark.name().into(),
                season_hours: 900,
                set: Some(regime_set(rng)),
                fallback_reason: String::new(),
            },
            RegimeSet {
                name: SolarRegime::Clear.name().into(),
                season_hours: 30,
                set: None,
                fallback_reason: "only 20 decision hours at least 24 h apart could be drawn from 30 samples, \
                                  45 wanted"
                    .into(),
            },
            RegimeSet {
                name: SolarRegime::Cloudy.name().into(),
                season_hours: 700,
                set: Some(regime_set(rng)),
                fallback_reason: String::new(),
            },
        ],
    }
}

/// A model-residual bound of the shape `ddrmpc-train fit --model-log`
/// writes (numbers made up, not fitted): δ_k grows with the lead.
pub fn example_model_residual(horizon: usize) -> crate::artifact::ModelResidual {
    let scale_k: Vec<f64> = (1..=horizon).map(|k| 0.1 + 0.05 * k as f64).collect();
    let calibration_scores: Vec<f64> = (0..45).map(|i| -0.5 + 0.06 * i as f64).collect();
    let order_statistic_k = 44;
    let theta = calibration_scores[order_statistic_k - 1];
    crate::artifact::ModelResidual {
        floor_raise_k: scale_k.iter().map(|s| (theta * s).max(0.0)).collect(),
        scale_k,
        theta,
        epsilon: 0.05,
        beta: 0.10,
        n_shape: 500,
        calibration_scores,
        order_statistic_k,
        calib_hours_utc: (0..45).map(|i| 1_514_764_800 + i * 86_400).collect(),
        out_of_sample_from_utc: Some(1_514_764_800),
        log: InputFile {
            path: "none (synthetic example)".into(),
            sha256: hex(&sha256(b"")),
            bytes: 0,
        },
    }
}

/// A post-processing of the shape `ddrmpc-train` fits (coefficients
/// made up, not fitted): temperature from the provider and the last
/// reading, solar from the provider, the clear sky and smart persistence.
pub fn example_post_processing(horizon: usize) -> crate::mos::PostProcessing {
    use crate::mos::{PostProcessing, SolarFeature, TempFeature};
    PostProcessing {
        temp_features: vec![TempFeature::Intercept, TempFeature::Provider, TempFeature::LastTemp],
        temp_coef: (0..horizon)
            .map(|k| {
                let w = 0.5 / (k as f64 + 1.0);
                vec![0.1, 1.0 - w, w]
            })
            .collect(),
        solar_features: vec![
            SolarFeature::ClearSky,
            SolarFeature::Provider,
            SolarFeature::SmartPersistence,
            SolarFeature::ClearSkyIfDarkBefore,
        ],
        solar_coef: (0..horizon)
            .map(|k| {
                let w = 0.7 / (k as f64 + 1.0);
                vec![0.05, 0.9 - w, w, 0.3]
            })
            .collect(),
        floor_w_m2: 50.0,
        provenance: vec![("kind".into(), "example fixture (not fitted)".into())],
        held_out_hours_utc: vec![TRAIN_START_UTC + 86_400, TRAIN_START_UTC + 3 * 86_400],
    }
}

/// Air, floor, roof, wall of the default 40 m × 13 m × 4 m greenhouse,
/// zero-order hold at Δt = 3600 s by 4096 second-order Taylor substeps
/// (the roof's time constant is about a minute, the substep under a second).
pub fn greenhouse_model() -> DiscreteModel {
    let c_j_per_k = [
        1.2 * 1006.0 * 2080.0 * 3.0, // air with internal mass
        520.0 * 0.15 * 2300.0 * 880.0,
        520.0 * 1.7 * 1250.0,
        424.0 * 1.7 * 1250.0,
    ];
    // Conductances [W/K]: surface films h·A, infiltration 0.75 ach, slab to ground.
    let (g_air_floor, g_air_roof, g_air_wall) = (5.0 * 520.0, 7.7 * 520.0, 7.7 * 424.0);
    let (g_roof_amb, g_wall_amb) = (25.0 * 520.0, 25.0 * 424.0);
    let g_infiltration = 0.75 / 3600.0 * 2080.0 * 1.2 * 1006.0;
    let g_floor_ground = 520.0 / (0.5 + 0.15 / 1.4 / 2.0);
    let mut k = [[0.0; 4]; 4];
    let mut couple = |i: usize, j: usize, g: f64| {
        k[i][i] -= g;
        k[j][j] -= g;
        k[i][j] += g;
        k[j][i] += g;
    };
    couple(0, 1, g_air_floor);
    couple(0, 2, g_air_roof);
    couple(0, 3, g_air_wall);
    // Inputs [heating W; solar W/m²; ambient °C; ground °C].
    let mut e = [[0.0; 4]; 4];
    e[0][0] = 1.0;
    e[0][1] = 0.8 * 0.4 * 520.0;
    e[1][1] = 0.8 * 0.6 * 520.0;
    e[2][1] = 0.05 * 520.0;
    for (node, g) in [(0, g_infiltration), (2, g_roof_amb), (3, g_wall_amb)] {
        k[node][node] -= g;
        e[node][2] += g;
    }
    k[1][1] -= g_floor_ground;
    e[1][3] += g_floor_ground;
    let a_c: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| k[i][j] / c_j_per_k[i]).collect())
        .collect();
    let b_c: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| e[i][j] / c_j_per_k[i]).collect())
        .collect();
    let dt_s = 3600.0;
    let doublings = 12;
    let delta = dt_s / f64::from(1u32 << doublings);
    let a2 = mat_mul(&a_c, &a_c);
    let mut phi: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            (0..4)
                .map(|j| f64::from(u8::from(i == j)) + a_c[i][j] * delta + a2[i][j] * delta * delta / 2.0)
                .collect()
        })
        .collect();
    let gamma_left: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            (0..4)
                .map(|j| f64::from(u8::from(i == j)) * delta + a_c[i][j] * delta * delta / 2.0)
                .collect()
        })
        .collect();
    let mut gamma = mat_mul(&gamma_left, &b_c);
    for _ in 0..doublings {
        let phi_gamma = mat_mul(&phi, &gamma);
        for i in 0..4 {
            for j in 0..4 {
                gamma[i][j] += phi_gamma[i][j];
            }
        }
        phi = mat_mul(&phi, &phi);
    }
    DiscreteModel {
        states: ["air", "floor", "roof", "wall"].map(String::from).to_vec(),
        disturbances: ["solar", "ambient", "ground"].map(String::from).to_vec(),
        dt_s,
        a: phi,
        b_u: gamma.iter().map(|row| row[0]).collect(),
        b_v: gamma.iter().map(|row| row[1..4].to_vec()).collect(),
        b_w: gamma.iter().map(|row| vec![row[2], row[1]]).collect(),
    }
}

/// 25 support vectors (all boundary: α = 1/25 < 1/(Nν) = 0.1) with equal weights drawn around 0 with scales
/// `sigma`, Q = diag(1/σ), θ the largest score of 45 calibration draws
/// (ε = 0.05, β = 0.10: k* = N_calib, ARCHITECTURE §4.2).
fn svc_set(sigma: &[f64], n_train: usize, rng: &mut ChaCha8Rng) -> SvcSet {
    let h = sigma.len();
    let n_sv = 25;
    let n_calib = 45;
    let q: Vec<Vec<f64>> = (0..h)
        .map(|i| (0..h).map(|j| if i == j { 1.0 / sigma[i] } else { 0.0 }).collect())
        .collect();
    let draw = |rng: &mut ChaCha8Rng| -> Vec<f64> {
        sigma
            .iter()
            .map(|s| s * Distribution::<f64>::sample(&StandardNormal, rng))
            .collect()
    };
    let support_vectors: Vec<Vec<f64>> = (0..n_sv).map(|_| draw(rng)).collect();
    let alpha = vec![1.0 / n_sv as f64; n_sv];
    let l: Vec<f64> = (0..h)
        .map(|k| {
            let (lo, hi) = support_vectors
                .iter()
                .map(|u| u[k] / sigma[k])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
            1.01 * (hi - lo)
        })
        .collect();
    let mut set = SvcSet {
        q,
        support_vectors,
        alpha,
        theta: 0.0,
        nu: 0.05,
        l,
        n_train,
        n_bsv: n_sv,
        n_calib,
        epsilon: 0.05,
        beta: 0.10,
        calibration_scores: Vec::new(),
        order_statistic_k: n_calib,
        train_hours_utc: (0..n_train as i64).map(|i| TRAIN_START_UTC + 3600 * i).collect(),
        calib_hours_utc: (0..n_calib as i64)
            .map(|i| TRAIN_START_UTC + 86_400 * (10 + i))
            .collect(),
        prefixes: Vec::new(),
    };
    let calib: Vec<Vec<f64>> = (0..n_calib).map(|_| draw(rng)).collect();
    let mut scores: Vec<f64> = calib.iter().map(|w| set.score(w)).collect();
    scores.sort_by(f64::total_cmp);
    set.theta = scores[n_calib - 1];
    set.calibration_scores = scores;
    // Lead-aware prefixes: Q_k = diag(1/σ_0..k), θ_k the largest prefix score.
    for k in 1..=h {
        set.prefixes.push(PrefixSet {
            q: (0..k)
                .map(|i| (0..k).map(|j| if i == j { 1.0 / sigma[i] } else { 0.0 }).collect())
                .collect(),
            theta: 0.0,
            calibration_scores: Vec::new(),
            order_statistic_k: n_calib,
        });
        let view = set.prefix_set(k);
        let mut sc: Vec<f64> = calib.iter().map(|w| view.score(&w[..k])).collect();
        sc.sort_by(f64::total_cmp);
        let p = &mut set.prefixes[k - 1];
        p.theta = sc[n_calib - 1];
        p.calibration_scores = sc;
    }
    set
}
