//! The hand-made models, sets and artifacts the LP tests (`lp_*.rs`) share,
//! and brute-force support functions to check the LP's against.
#![allow(dead_code)] // each test binary uses its own part of these helpers

use ddrmpc_online::artifact::{
    Artifact, Cost, Estimator, PrefixSet, Provenance, Sets, SiteInfo, SvcSet, FORMAT_VERSION,
};
use ddrmpc_online::model::DiscreteModel;
use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::step::StepInput;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded test data: ChaCha8 with a fixed seed per test.
pub struct Rng(pub ChaCha8Rng);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(ChaCha8Rng::seed_from_u64(seed))
    }
    pub fn uniform(&mut self) -> f64 {
        self.0.random::<f64>()
    }
    pub fn normal(&mut self) -> f64 {
        // Box–Muller; 1 − U keeps the log argument in (0, 1].
        let (u1, u2) = (1.0 - self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// A two-node (air, floor) model with greenhouse-like magnitudes:
/// 300 kW lifts the air by about 18 K in an hour.
pub fn model() -> DiscreteModel {
    let b_v = vec![vec![0.004, 0.15, 0.0], vec![0.006, 0.01, 0.04]];
    DiscreteModel {
        states: vec!["air".into(), "floor".into()],
        disturbances: vec!["solar".into(), "ambient".into(), "ground".into()],
        dt_s: 3600.0,
        a: vec![vec![0.6, 0.2], vec![0.1, 0.85]],
        b_u: vec![6e-5, 4e-6],
        b_w: b_v.iter().map(|r| vec![r[1], r[0]]).collect(),
        b_v,
    }
}

pub fn svc_set(samples: &[Vec<f64>], calib: &[Vec<f64>], sigma: &[f64]) -> SvcSet {
    let d = sigma.len();
    let q: Vec<Vec<f64>> = (0..d)
        .map(|r| (0..d).map(|c| if r == c { 1.0 / sigma[r] } else { 0.0 }).collect())
        .collect();
    let n = samples.len();
    let mut set = SvcSet {
        q,
        support_vectors: samples.to_vec(),
        alpha: vec![1.0 / n as f64; n],
        theta: 0.0,
        nu: 0.05,
        l: vec![0.0; d],
        n_train: n,
        n_bsv: n,
        n_calib: calib.len(),
        epsilon: 0.05,
        beta: 0.1,
        calibration_scores: Vec::new(),
        order_statistic_k: calib.len(),
        // Made-up decision hours, one per sample, so that the set validates.
        train_hours_utc: (0..n as i64).map(|i| i * 3600).collect(),
        calib_hours_utc: (0..calib.len() as i64).map(|i| (n as i64 + i) * 3600).collect(),
        prefixes: Vec::new(),
    };
    let mut scores: Vec<f64> = calib.iter().map(|u| set.score(u)).collect();
    scores.sort_by(f64::total_cmp);
    set.theta = *scores.last().expect("calibration samples");
    set.calibration_scores = scores;
    // Lead-aware prefixes: Q_k = diag(1/σ_0..k), θ_k the largest prefix score.
    for k in 1..=d {
        set.prefixes.push(PrefixSet {
            q: (0..k)
                .map(|r| (0..k).map(|c| if r == c { 1.0 / sigma[r] } else { 0.0 }).collect())
                .collect(),
            theta: 0.0,
            calibration_scores: Vec::new(),
            order_statistic_k: calib.len(),
        });
        let view = set.prefix_set(k);
        let mut sc: Vec<f64> = calib.iter().map(|u| view.score(&u[..k])).collect();
        sc.sort_by(f64::total_cmp);
        let p = &mut set.prefixes[k - 1];
        p.theta = *sc.last().expect("calibration samples");
        p.calibration_scores = sc;
    }
    set
}

/// Correlated errors growing with the lead; solar errors are zero where the
/// "forecast" is night.
pub fn samples(rng: &mut Rng, n: usize, h: usize, std0: f64, growth: f64, night: &[bool]) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            let mut e = 0.0;
            (0..h)
                .map(|k| {
                    e = 0.7 * e + std0 * (1.0 + growth * k as f64) * rng.normal();
                    if night.get(k).copied().unwrap_or(false) {
                        0.0
                    } else {
                        e
                    }
                })
                .collect()
        })
        .collect()
}

pub fn artifact(seed: u64, h: usize, n_sv: usize) -> Artifact {
    let mut rng = Rng::new(seed);
    let amb = samples(&mut rng, n_sv, h, 1.2, 0.3, &[]);
    let amb_cal = samples(&mut rng, 45, h, 1.2, 0.3, &[]);
    let sol = samples(&mut rng, n_sv, h, 60.0, 0.2, &[]);
    let sol_cal = samples(&mut rng, 45, h, 60.0, 0.2, &[]);
    let sd = |s: &[Vec<f64>], k: usize| (s.iter().map(|v| v[k] * v[k]).sum::<f64>() / s.len() as f64).sqrt();
    let sig_amb: Vec<f64> = (0..h).map(|k| sd(&amb, k)).collect();
    let sig_sol: Vec<f64> = (0..h).map(|k| sd(&sol, k)).collect();
    let u_max_w = 300e3;
    Artifact {
        format_version: FORMAT_VERSION,
        horizon: h,
        u_max_w,
        model: model(),
        schedule: Schedule::default(),
        site: SiteInfo {
            name: "test".into(),
            latitude_deg: 41.96,
            longitude_deg: -87.93,
            ground_c: 18.0,
        },
        cost: Cost {
            penalty_kwh_per_k: 1e3 * u_max_w / 1e3,
        },
        sets: Sets {
            ambient: svc_set(&amb, &amb_cal, &sig_amb),
            solar: svc_set(&sol, &sol_cal, &sig_sol),
            solar_clear_sky: None,
            solar_regimes: None,
        },
        rmpc_sigma: sig_amb.iter().chain(&sig_sol).copied().collect(),
        estimator: Estimator {
            gain: vec![0.0; 2],
            process_noise_k2: vec![0.0; 2],
            measurement_noise_k2: 1.0,
        },
        provenance: Provenance {
            tool: "test".into(),
            tool_version: "0".into(),
            created_at_utc: "2017-01-01T00:00:00Z".into(),
            site_file: String::new(),
            inputs: Vec::new(),
            train_season: [String::new(), String::new()],
            seed,
            settings: Vec::new(),
        },
        post_processing: None,
        model_residual: None,
        node_limit: None,
    }
}

pub struct Case {
    pub x0: Vec<f64>,
    pub amb: Vec<f64>,
    pub sol: Vec<f64>,
    pub floors: Vec<f64>,
}

impl Case {
    pub fn input(&self) -> StepInput<'_> {
        StepInput {
            // 2018-01-15T17:00:00Z, a January midday at the example site
            // (the cases are winter hours with some sun).
            time_utc: 1_516_035_600,
            x0_c: &self.x0,
            forecast_ambient_c: &self.amb,
            forecast_solar_w_m2: &self.sol,
            floors_c: &self.floors,
        }
    }
}

/// Winter-like hours: cold outside, some with sun, day or night floors.
pub fn case(rng: &mut Rng, h: usize) -> Case {
    let air = 21.0 + 5.0 * rng.uniform();
    let t_out = -8.0 + 12.0 * rng.uniform();
    let sunny = rng.uniform() < 0.5;
    let day = rng.uniform() < 0.6;
    Case {
        x0: vec![air, air - 2.0 + rng.uniform()],
        amb: (0..h).map(|k| t_out + 0.5 * k as f64).collect(),
        sol: (0..h)
            .map(|k| {
                if sunny && k >= 1 {
                    150.0 + 100.0 * rng.uniform()
                } else {
                    0.0
                }
            })
            .collect(),
        floors: (0..h).map(|k| if day || k >= 3 { 25.0 } else { 18.0 }).collect(),
    }
}

pub fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1.0)
}

/// Brute force for d = 2: the polygon {f ≤ θ} ∩ {w ≥ lower} has its vertices
/// on the breakpoint lines of f (rows of Q through each SV) and on the bound
/// lines, so max cᵀw is the max over the points where such a line meets the
/// level set f = θ, and over the bound lines' intersections with each other.
pub fn brute_support_2d(
    f: &dyn Fn(&[f64]) -> f64,
    theta: f64,
    lines: &[([f64; 2], f64)],
    lower: Option<[f64; 2]>,
    c: [f64; 2],
) -> f64 {
    let inside = |w: &[f64; 2]| lower.is_none_or(|l| w[0] >= l[0] - 1e-9 && w[1] >= l[1] - 1e-9);
    let mut all_lines = lines.to_vec();
    if let Some(l) = lower {
        all_lines.push(([1.0, 0.0], l[0]));
        all_lines.push(([0.0, 1.0], l[1]));
    }
    let mut best = f64::NEG_INFINITY;
    let mut consider = |w: [f64; 2]| {
        if inside(&w) && f(&w) <= theta + 1e-9 {
            best = best.max(c[0] * w[0] + c[1] * w[1]);
        }
    };
    for &(n, off) in &all_lines {
        // Points p + t·dir on nᵀw = off.
        let nn = n[0] * n[0] + n[1] * n[1];
        let p = [n[0] * off / nn, n[1] * off / nn];
        let dir = [-n[1], n[0]];
        let at = |t: f64| [p[0] + t * dir[0], p[1] + t * dir[1]];
        let g = |t: f64| f(&at(t));
        // f is convex along the line: golden-section for its minimiser.
        let (mut lo, mut hi) = (-1e4, 1e4);
        for _ in 0..200 {
            let m1 = lo + (hi - lo) * 0.382;
            let m2 = lo + (hi - lo) * 0.618;
            if g(m1) < g(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        let t0 = 0.5 * (lo + hi);
        if g(t0) > theta {
            continue;
        }
        consider(at(t0));
        for side in [-1.0, 1.0] {
            let (mut a, mut b) = (t0, t0 + side * 1e4);
            for _ in 0..200 {
                let m = 0.5 * (a + b);
                if g(m) <= theta {
                    a = m;
                } else {
                    b = m;
                }
            }
            consider(at(a));
        }
        // Intersections with the other lines that lie inside.
        for &(n2, off2) in &all_lines {
            let det = n[0] * n2[1] - n[1] * n2[0];
            if det.abs() > 1e-12 {
                consider([(off * n2[1] - n[1] * off2) / det, (n[0] * off2 - off * n2[0]) / det]);
            }
        }
    }
    best
}
