//! Structure checks of the robust MPC LP on small hand-made models and sets
//! (seeded): dualisation against primal and brute-force support functions,
//! plain against substituted form, mode equivalences, robustness of solved
//! policies against the independent worst case, and the data-update path.

use ddrmpc_online::artifact::{
    Artifact, Cost, Estimator, PrefixSet, Provenance, Sets, SiteInfo, SvcSet, FORMAT_VERSION,
};
use ddrmpc_online::lp::robust::{dual_support, DualForm};
use ddrmpc_online::lp::Formulation;
use ddrmpc_online::model::{DiscreteModel, W_AMBIENT, W_SOLAR};
use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::sets::{BudgetSet, SvcPolytope, WScale};
use ddrmpc_online::step::{oracle_set, Controller, ControllerOptions, Mode, Policy, Status, StepInput};
use ddrmpc_online::worst_case::{budget_support, svc_support, WorstCase, WorstCaseReport};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded test data: ChaCha8 with a fixed seed per test.
struct Rng(ChaCha8Rng);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(ChaCha8Rng::seed_from_u64(seed))
    }
    fn uniform(&mut self) -> f64 {
        self.0.random::<f64>()
    }
    fn normal(&mut self) -> f64 {
        // Box–Muller; 1 − U keeps the log argument in (0, 1].
        let (u1, u2) = (1.0 - self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// A two-node (air, floor) model with greenhouse-like magnitudes:
/// 300 kW lifts the air by about 18 K in an hour.
fn model() -> DiscreteModel {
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

fn svc_set(samples: &[Vec<f64>], calib: &[Vec<f64>], sigma: &[f64]) -> SvcSet {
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
        train_hours_utc: Vec::new(),
        calib_hours_utc: Vec::new(),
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
fn samples(rng: &mut Rng, n: usize, h: usize, std0: f64, growth: f64, night: &[bool]) -> Vec<Vec<f64>> {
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

fn artifact(seed: u64, h: usize, n_sv: usize) -> Artifact {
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
        dt_s: 3600.0,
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
    }
}

struct Case {
    x0: Vec<f64>,
    amb: Vec<f64>,
    sol: Vec<f64>,
    floors: Vec<f64>,
}

impl Case {
    fn input(&self) -> StepInput<'_> {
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
fn case(rng: &mut Rng, h: usize) -> Case {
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

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1.0)
}

/// Brute force for d = 2: the polygon {f ≤ θ} ∩ {w ≥ lower} has its vertices
/// on the breakpoint lines of f (rows of Q through each SV) and on the bound
/// lines, so max cᵀw is the max over the points where such a line meets the
/// level set f = θ, and over the bound lines' intersections with each other.
fn brute_support_2d(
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

#[test]
fn support_function_matches_brute_force_on_tiny_sets() {
    let mut rng = Rng::new(7);
    for trial in 0..6 {
        let svs: Vec<Vec<f64>> = (0..4).map(|_| vec![rng.normal(), 2.0 * rng.normal()]).collect();
        let q = vec![vec![1.0, 0.3 * rng.normal()], vec![0.2 * rng.normal(), 0.5]];
        let mut set = svc_set(&svs, &svs, &[1.0, 1.0]);
        set.q = q.clone();
        set.alpha = vec![0.4, 0.3, 0.2, 0.1];
        let centre: Vec<f64> = (0..2).map(|c| svs.iter().map(|u| u[c]).sum::<f64>() / 4.0).collect();
        set.theta = set.score(&centre) + 0.5 + rng.uniform();
        let lines: Vec<([f64; 2], f64)> = svs
            .iter()
            .flat_map(|u| q.iter().map(move |r| ([r[0], r[1]], r[0] * u[0] + r[1] * u[1])))
            .collect();
        // The bound cuts through the set: its corner is near the centre.
        let lower = if trial % 2 == 0 {
            None
        } else {
            Some([centre[0] - 0.3, centre[1] - 0.5])
        };
        let poly = SvcPolytope::new("test", &set, &[1.0, 1.0]).expect("valid set");
        for _ in 0..4 {
            let c = [rng.normal(), rng.normal()];
            let brute = brute_support_2d(&|w| set.score(w), set.theta, &lines, lower, c);
            let primal = svc_support(&set, &c, lower.as_ref().map(|l| &l[..])).expect("primal LP");
            let v_hat = lower.map(|l| [-l[0], -l[1]]);
            let plain =
                dual_support(DualForm::SvcPlain(&poly), &c, v_hat.as_ref().map(|v| &v[..])).expect("plain dual");
            let subst =
                dual_support(DualForm::SvcSubstituted(&poly), &c, v_hat.as_ref().map(|v| &v[..])).expect("substituted");
            assert!(
                (primal - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "primal {primal} vs brute force {brute}"
            );
            assert!(
                (plain - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "plain dual {plain} vs brute force {brute}"
            );
            assert!(
                (subst - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "substituted {subst} vs brute force {brute}"
            );
            let knap =
                dual_support(DualForm::SvcKnapsack(&poly), &c, v_hat.as_ref().map(|v| &v[..])).expect("knapsack");
            assert!(
                (knap - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "knapsack {knap} vs brute force {brute}"
            );
        }
    }
}

#[test]
fn budget_support_matches_brute_force_and_dual() {
    let mut rng = Rng::new(11);
    // H = 1: w = (ambient, solar), both components of the budget set.
    for trial in 0..6 {
        let sigma = [0.5 + rng.uniform(), 20.0 + 50.0 * rng.uniform()];
        let omega = 0.5 + 2.0 * rng.uniform();
        let lower = if trial % 2 == 0 {
            None
        } else {
            Some(-10.0 * rng.uniform())
        };
        let f = |w: &[f64]| w[0].abs() / sigma[0] + w[1].abs() / sigma[1];
        let lines = [([1.0, 0.0], 0.0), ([0.0, 1.0], 0.0)];
        let set = BudgetSet::new(&sigma, &WScale::unit(2), omega).expect("valid budget");
        for _ in 0..4 {
            let c = [rng.normal(), 0.05 * rng.normal()];
            let brute = brute_support_2d(&f, omega, &lines, lower.map(|l| [-1e9, l]), c);
            let lo = lower.map(|l| vec![l]);
            let primal = budget_support(&sigma, omega, &c, lo.as_deref()).expect("primal LP");
            let v_hat = lower.map(|l| vec![-l]);
            let dual = dual_support(DualForm::Budget(&set), &c, v_hat.as_deref()).expect("dual");
            assert!(
                (primal - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "primal {primal} vs brute {brute}"
            );
            assert!(
                (dual - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "dual {dual} vs brute {brute}"
            );
        }
    }
}

#[test]
fn predicted_air_matches_model_simulation() {
    let art = artifact(1, 5, 20);
    let mut ctl = Controller::new(&art, Mode::Cempc, ControllerOptions::default()).expect("controller");
    let mut rng = Rng::new(2);
    for _ in 0..5 {
        let c = case(&mut rng, 5);
        let out = ctl.step(&c.input());
        assert_eq!(out.status, Status::Optimal);
        let mut x = c.x0.clone();
        for k in 0..5 {
            x = art
                .model
                .step(&x, out.policy.h_w[k], &[c.sol[k], c.amb[k], art.site.ground_c]);
            assert!((x[0] - out.predicted_air_c[k]).abs() < 1e-9, "lead {k}");
            // CEMPC worst case is over {0}.
            assert!((out.worst_case_air_c[k] - out.predicted_air_c[k]).abs() < 1e-9);
            assert!(out.predicted_air_c[k] >= c.floors[k] - 1e-6);
        }
    }
}

fn check_robust(art: &Artifact, mode: Mode, physical_bounds: bool, seed: u64) {
    let h = art.horizon;
    let opts = ControllerOptions {
        physical_bounds,
        ..ControllerOptions::default()
    };
    let mut ctl = Controller::new(art, mode, opts).expect("controller");
    let set = oracle_set(art, mode);
    let mut oracle =
        WorstCase::new(&art.model, h, art.site.ground_c, art.u_max_w, set, physical_bounds).expect("oracle");
    let mut rng = Rng::new(seed);
    let mut report = WorstCaseReport {
        air_min_c: vec![],
        u_min_w: vec![],
        u_max_w: vec![],
    };
    for _ in 0..4 {
        let c = case(&mut rng, h);
        let out = ctl.step(&c.input());
        assert!(
            matches!(out.status, Status::Optimal | Status::Soft),
            "{mode:?}: {:?}",
            out.status
        );
        oracle
            .evaluate(&c.x0, &c.amb, &c.sol, &out.policy, true, &mut report)
            .expect("worst case");
        // With slack in use the ρ-weighted objective dominates clarabel's
        // relative tolerances, so soft steps are checked to 1e-5 K.
        let tol = if out.status == Status::Optimal { 1e-6 } else { 1e-5 };
        for k in 0..h {
            // Slack is per floor; the LP's max slack bounds each of them.
            assert!(
                report.air_min_c[k] + out.max_slack_k >= c.floors[k] - tol,
                "{mode:?} k={}: worst air {} + slack {} < floor {}",
                k + 1,
                report.air_min_c[k],
                out.max_slack_k,
                c.floors[k]
            );
            assert!((report.air_min_c[k] - out.worst_case_air_c[k]).abs() < 1e-6);
            assert!(
                report.u_min_w[k] >= -1e-6 * art.u_max_w,
                "{mode:?} u_{k} min {}",
                report.u_min_w[k]
            );
            assert!(
                report.u_max_w[k] <= art.u_max_w * (1.0 + 1e-6),
                "{mode:?} u_{k} max {}",
                report.u_max_w[k]
            );
        }
    }
}

#[test]
fn ddrmpc_policies_are_robust_over_the_svc_sets() {
    let art = artifact(3, 5, 30);
    check_robust(&art, Mode::Ddrmpc, true, 4);
    check_robust(&art, Mode::Ddrmpc, false, 5);
}

#[test]
fn lead_aware_policies_are_robust_over_the_prefix_sets() {
    let art = artifact(21, 5, 30);
    check_robust(&art, Mode::DdrmpcLead, true, 22);
    check_robust(&art, Mode::DdrmpcLead, false, 23);
}

/// The one-lead set {u : Σ_i α_i |q (u − u_i)| ≤ θ₁} is an interval; its ends by bisection.
fn interval(set: &SvcSet) -> (f64, f64) {
    let view = set.prefix_set(1);
    let f = |u: f64| view.score(&[u]);
    let centre = view.support_vectors.iter().map(|v| v[0]).sum::<f64>() / view.support_vectors.len() as f64;
    assert!(f(centre) <= view.theta, "the mean of the SVs lies in the set");
    let end = |dir: f64| {
        let (mut inside, mut outside) = (centre, centre + dir);
        while f(outside) <= view.theta {
            outside = centre + 2.0 * (outside - centre);
        }
        for _ in 0..200 {
            let mid = 0.5 * (inside + outside);
            if f(mid) <= view.theta {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        inside
    };
    (end(-1.0), end(1.0))
}

#[test]
fn lead_aware_first_hour_worst_case_is_the_one_lead_interval() {
    // air_1 = nominal + b_amb w_amb,0 + b_sol w_sol,0: its minimum over the
    // first-lead sets is at an end of each interval (solar clipped at −v̂₀).
    let art = artifact(24, 5, 30);
    let (a_lo, a_hi) = interval(&art.sets.ambient);
    let (s_lo, s_hi) = interval(&art.sets.solar);
    let b = &art.model.b_w[0];
    let mut ctl = Controller::new(&art, Mode::DdrmpcLead, ControllerOptions::default()).expect("controller");
    let mut rng = Rng::new(25);
    for _ in 0..4 {
        let c = case(&mut rng, 5);
        let out = ctl.step(&c.input());
        assert!(out.status != Status::Fallback);
        let lo_s = s_lo.max(-c.sol[0].max(0.0));
        let expect = out.predicted_air_c[0]
            + (b[W_AMBIENT] * a_lo).min(b[W_AMBIENT] * a_hi)
            + (b[W_SOLAR] * lo_s).min(b[W_SOLAR] * s_hi);
        assert!(
            (out.worst_case_air_c[0] - expect).abs() < 1e-6,
            "worst air_1 {} vs interval {expect}",
            out.worst_case_air_c[0]
        );
    }
}

#[test]
fn lead_aware_formulations_have_the_plain_optimum() {
    let art = artifact(26, 5, 25);
    let mut rng = Rng::new(27);
    let opts = ControllerOptions::default();
    let build = |f| Controller::with_formulation(&art, Mode::DdrmpcLead, opts, f).expect("controller");
    let mut plain = build(Formulation::Plain);
    let mut fast = [build(Formulation::Knapsack), build(Formulation::Generated)];
    let mut joint = Controller::new(&art, Mode::Ddrmpc, opts).expect("joint");
    assert!(fast[1].lp_dims().0 < joint.lp_dims().0, "prefix sets are smaller");
    for _ in 0..4 {
        let c = case(&mut rng, 5);
        let a = plain.step(&c.input());
        assert!(a.status != Status::Fallback);
        for f in fast.iter_mut() {
            let b = f.step(&c.input());
            assert!(
                rel_diff(a.objective_kwh, b.objective_kwh) <= 1e-6,
                "{} vs {}",
                a.objective_kwh,
                b.objective_kwh
            );
        }
        let _ = joint.step(&c.input());
    }
}

#[test]
fn rmpc_policies_are_robust_over_the_budget_set() {
    let art = artifact(6, 5, 10);
    check_robust(&art, Mode::Rmpc { omega: 3.0 }, true, 7);
    check_robust(&art, Mode::Rmpc { omega: 6.0 }, false, 8);
}

#[test]
fn every_formulation_has_the_plain_optimum() {
    let art = artifact(9, 5, 25);
    let mut rng = Rng::new(10);
    for pb in [true, false] {
        let opts = ControllerOptions {
            physical_bounds: pb,
            ..ControllerOptions::default()
        };
        let build = |f| Controller::with_formulation(&art, Mode::Ddrmpc, opts, f).expect("controller");
        let mut plain = build(Formulation::Plain);
        let mut others = [
            build(Formulation::Substituted),
            build(Formulation::Knapsack),
            build(Formulation::Generated),
        ];
        let dims: Vec<usize> = others.iter().map(|c| c.lp_dims().0).collect();
        assert!(plain.lp_dims().0 > dims[0] && dims[0] > dims[1], "{dims:?}");
        assert_eq!(dims[1], dims[2], "generated = knapsack variables");
        assert!(
            others[2].lp_dims().1 < others[1].lp_dims().1 / 2,
            "slots hold few pieces: {:?} vs {:?}",
            others[2].lp_dims(),
            others[1].lp_dims()
        );
        let mut exact_rounds = 0;
        for _ in 0..4 {
            let c = case(&mut rng, 5);
            let a = plain.step(&c.input());
            assert!(a.status != Status::Fallback);
            for other in others.iter_mut() {
                let b = other.step(&c.input());
                assert!(b.status != Status::Fallback);
                assert!(
                    rel_diff(a.objective_kwh, b.objective_kwh) <= 1e-6,
                    "{} vs {}",
                    a.objective_kwh,
                    b.objective_kwh
                );
            }
            let (rounds, used_full) = others[2].piece_generation().expect("generated form");
            assert!(rounds >= 1);
            if !used_full {
                exact_rounds += 1;
            }
        }
        assert!(
            exact_rounds >= 3,
            "piece generation converged in only {exact_rounds} of 4 steps"
        );
    }
}

#[test]
fn cempc_equals_ddrmpc_with_the_set_shrunk_to_zero_and_rmpc_with_zero_budget() {
    let mut art = artifact(12, 5, 10);
    for set in [&mut art.sets.ambient, &mut art.sets.solar] {
        set.support_vectors = vec![vec![0.0; 5]];
        set.alpha = vec![1.0];
        set.theta = 0.0;
    }
    let opts = ControllerOptions::default();
    let mut cempc = Controller::new(&art, Mode::Cempc, opts).expect("cempc");
    let mut ddr = Controller::new(&art, Mode::Ddrmpc, opts).expect("ddrmpc");
    let mut rmpc0 = Controller::new(&art, Mode::Rmpc { omega: 0.0 }, opts).expect("rmpc");
    let mut rng = Rng::new(13);
    for _ in 0..4 {
        let c = case(&mut rng, 5);
        let a = cempc.step(&c.input());
        let b = ddr.step(&c.input());
        let r = rmpc0.step(&c.input());
        for o in [&b, &r] {
            assert!(o.status != Status::Fallback);
            assert!(
                rel_diff(a.objective_kwh, o.objective_kwh) <= 1e-6,
                "{} vs {}",
                a.objective_kwh,
                o.objective_kwh
            );
            assert!((a.heating_w - o.heating_w).abs() <= 1e-4 * art.u_max_w);
        }
    }
}

#[test]
fn data_update_path_equals_a_fresh_build() {
    let art = artifact(14, 5, 20);
    let mut rng = Rng::new(15);
    for mode in [Mode::Ddrmpc, Mode::Rmpc { omega: 2.0 }, Mode::Cempc] {
        let mut warm = Controller::new(&art, mode, ControllerOptions::default()).expect("controller");
        for _ in 0..3 {
            let c = case(&mut rng, 5);
            let a = warm.step(&c.input());
            let b = Controller::new(&art, mode, ControllerOptions::default())
                .expect("fresh")
                .step(&c.input());
            assert_eq!(a.status, b.status);
            assert!(
                rel_diff(a.objective_kwh, b.objective_kwh) <= 1e-7,
                "{mode:?}: {} vs {}",
                a.objective_kwh,
                b.objective_kwh
            );
        }
    }
}

#[test]
fn robust_modes_cost_more_and_infeasible_floors_go_soft() {
    let art = artifact(16, 5, 20);
    let opts = ControllerOptions::default();
    let mut rng = Rng::new(17);
    let c = case(&mut rng, 5);
    let e: Vec<f64> = [Mode::Cempc, Mode::Rmpc { omega: 1.0 }, Mode::Rmpc { omega: 4.0 }]
        .iter()
        .map(|&m| {
            Controller::new(&art, m, opts)
                .expect("controller")
                .step(&c.input())
                .objective_kwh
        })
        .collect();
    assert!(
        e[0] <= e[1] + 1e-6 && e[1] <= e[2] + 1e-6,
        "energy not monotone in Ω: {e:?}"
    );
    let hot = Case {
        floors: vec![60.0; 5],
        ..c
    };
    let out = Controller::new(&art, Mode::Ddrmpc, opts)
        .expect("controller")
        .step(&hot.input());
    assert_eq!(out.status, Status::Soft);
    assert!(out.max_slack_k > 1.0);
    assert!(
        (out.heating_w - art.u_max_w).abs() <= 1e-3 * art.u_max_w,
        "full power against an unreachable floor"
    );
}

#[test]
fn invalid_input_and_fallback_rule() {
    let art = artifact(18, 5, 10);
    let mut ctl = Controller::new(&art, Mode::Ddrmpc, ControllerOptions::default()).expect("controller");
    let mut rng = Rng::new(19);
    let mut c = case(&mut rng, 5);
    c.amb[2] = f64::NAN;
    let out = ctl.step(&c.input());
    assert_eq!(out.status, Status::Fallback);
    assert_eq!(out.heating_w, art.u_max_w);
    assert!(ctl.try_step(&c.input()).is_err());
    c.amb[2] = 0.0;
    // Cold air: full power. Warm air: the CEMPC plan.
    c.x0 = vec![c.floors[0] + 0.5, c.floors[0]];
    let (p, _) = ctl.fallback(&c.input());
    assert_eq!(p.h_w[0], art.u_max_w);
    c.x0 = vec![c.floors[0] + 5.0, c.floors[0]];
    let (p, _) = ctl.fallback(&c.input());
    let cempc = Controller::new(&art, Mode::Cempc, ControllerOptions::default())
        .expect("cempc")
        .step(&c.input());
    assert!((p.h_w[0] - cempc.heating_w).abs() <= 1e-3 * art.u_max_w);
}

#[test]
fn switching_the_worst_case_report_off_changes_nothing_else() {
    let art = artifact(31, 5, 40);
    let mut rng = Rng::new(32);
    let off = ControllerOptions {
        worst_case_report: false,
        ..ControllerOptions::default()
    };
    for mode in [Mode::Ddrmpc, Mode::DdrmpcLead, Mode::Rmpc { omega: 3.0 }, Mode::Cempc] {
        let mut with = Controller::new(&art, mode, ControllerOptions::default()).unwrap();
        let mut without = Controller::new(&art, mode, off).unwrap();
        for _ in 0..4 {
            let c = case(&mut rng, 5);
            let (a, b) = (with.step(&c.input()), without.step(&c.input()));
            assert_eq!(a.heating_w, b.heating_w, "{mode:?}");
            assert_eq!(a.policy, b.policy, "{mode:?}");
            assert_eq!(a.status, b.status, "{mode:?}");
            assert_eq!(b.worst_case_air_c, b.predicted_air_c, "{mode:?}");
            assert!(!b.worst_case_ok, "{mode:?}");
            if mode != Mode::Cempc {
                assert!(a.worst_case_ok, "{mode:?}");
                // A robust plan's worst case is below its nominal prediction.
                assert!(
                    a.worst_case_air_c
                        .iter()
                        .zip(&a.predicted_air_c)
                        .all(|(w, p)| *w <= p + 1e-9),
                    "{mode:?}"
                );
            }
        }
    }
}

#[test]
fn greedy_budget_support_matches_the_budget_lp() {
    use ddrmpc_online::worst_case::budget_support_greedy;
    let mut rng = Rng::new(41);
    let mut buf = Vec::new();
    for case in 0..200 {
        let h = 1 + case % 6;
        let sigma: Vec<f64> = (0..2 * h)
            .map(|_| {
                if rng.uniform() < 0.15 {
                    0.0
                } else {
                    0.1 + 3.0 * rng.uniform()
                }
            })
            .collect();
        let omega = if case % 10 == 0 { 0.0 } else { 6.0 * rng.uniform() };
        let c: Vec<f64> = (0..2 * h)
            .map(|_| if rng.uniform() < 0.2 { 0.0 } else { rng.normal() })
            .collect();
        let bounded = case % 2 == 0;
        let lower: Vec<f64> = (0..h).map(|_| -2.0 * rng.uniform()).collect();
        let mut room = vec![f64::INFINITY; 2 * h];
        if bounded {
            for t in 0..h {
                room[h + t] = -lower[t];
            }
        }
        let greedy = budget_support_greedy(&sigma, omega, &c, &room, &mut buf);
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        let lp = -budget_support(&sigma, omega, &neg, bounded.then_some(&lower[..])).unwrap();
        assert!(
            rel_diff(greedy, lp) <= 1e-6,
            "case {case}: greedy {greedy} against the LP {lp} (σ {sigma:?}, Ω {omega}, c {c:?})"
        );
    }
}

/// The worst-case evaluator of `mode` with the primal lifted LPs and with the
/// controller's method (closed forms, knapsack duals), in that order.
fn primal_and_fast_oracles(art: &Artifact, mode: Mode, bound: bool) -> Vec<WorstCase> {
    use ddrmpc_online::worst_case::Method;
    [Method::Primal, Method::Knapsack]
        .into_iter()
        .map(|m| {
            WorstCase::with_method(
                &art.model,
                5,
                art.site.ground_c,
                art.u_max_w,
                oracle_set(art, mode),
                bound,
                m,
            )
            .unwrap()
        })
        .collect()
}

/// Every oracle's report (inputs included) for one policy at one case.
fn evaluate_all(oracles: &mut [WorstCase], c: &Case, policy: &Policy) -> Vec<WorstCaseReport> {
    oracles
        .iter_mut()
        .map(|o| {
            let mut r = WorstCaseReport {
                air_min_c: vec![],
                u_min_w: vec![],
                u_max_w: vec![],
            };
            o.evaluate(&c.x0, &c.amb, &c.sol, policy, true, &mut r).unwrap();
            r
        })
        .collect()
}

#[test]
fn rmpc_report_by_greedy_equals_the_primal_oracle() {
    let art = artifact(43, 5, 30);
    let mut rng = Rng::new(44);
    for omega in [0.0, 1.5, 6.0] {
        let mode = Mode::Rmpc { omega };
        let mut ctl = Controller::new(&art, mode, ControllerOptions::default()).unwrap();
        let mut oracles = primal_and_fast_oracles(&art, mode, true);
        for _ in 0..6 {
            let c = case(&mut rng, 5);
            let out = ctl.step(&c.input());
            let reports = evaluate_all(&mut oracles, &c, &out.policy);
            for k in 0..5 {
                assert!(
                    (reports[0].air_min_c[k] - reports[1].air_min_c[k]).abs() <= 1e-6,
                    "Ω {omega} k {k}: primal {} greedy {}",
                    reports[0].air_min_c[k],
                    reports[1].air_min_c[k]
                );
                let tol_w = 1e-7 * art.u_max_w;
                assert!(
                    (reports[0].u_min_w[k] - reports[1].u_min_w[k]).abs() <= tol_w,
                    "Ω {omega} k {k}"
                );
                assert!(
                    (reports[0].u_max_w[k] - reports[1].u_max_w[k]).abs() <= tol_w,
                    "Ω {omega} k {k}"
                );
                // The controller's own report is the greedy one.
                assert!(
                    (out.worst_case_air_c[k] - reports[1].air_min_c[k]).abs() <= 1e-9,
                    "Ω {omega} k {k}"
                );
            }
        }
    }
}

#[test]
fn svc_report_in_closed_form_equals_the_primal_oracle() {
    // Without the physical bound both blocks take the separable closed form
    // (`Method::Knapsack`); with it the ambient block does and the solar
    // block keeps the knapsack LP. Both against the primal lifted LPs.
    let art = artifact(45, 5, 30);
    let mut rng = Rng::new(46);
    for bound in [false, true] {
        let opts = ControllerOptions {
            physical_bounds: bound,
            ..ControllerOptions::default()
        };
        let mut ctl = Controller::new(&art, Mode::Ddrmpc, opts).unwrap();
        let mut oracles = primal_and_fast_oracles(&art, Mode::Ddrmpc, bound);
        for _ in 0..6 {
            let c = case(&mut rng, 5);
            let out = ctl.step(&c.input());
            let reports = evaluate_all(&mut oracles, &c, &out.policy);
            let tol_w = 1e-7 * art.u_max_w;
            for k in 0..5 {
                assert!(
                    (reports[0].air_min_c[k] - reports[1].air_min_c[k]).abs() <= 1e-6,
                    "bound {bound} k {k}: primal {} closed form {}",
                    reports[0].air_min_c[k],
                    reports[1].air_min_c[k]
                );
                assert!(
                    (reports[0].u_min_w[k] - reports[1].u_min_w[k]).abs() <= tol_w,
                    "bound {bound} k {k}: u min {} vs {}",
                    reports[0].u_min_w[k],
                    reports[1].u_min_w[k]
                );
                assert!(
                    (reports[0].u_max_w[k] - reports[1].u_max_w[k]).abs() <= tol_w,
                    "bound {bound} k {k}: u max {} vs {}",
                    reports[0].u_max_w[k],
                    reports[1].u_max_w[k]
                );
                // The controller's own report: the same closed form, exactly,
                // without the bound; with it the solar knapsack LP, whose slots
                // keep each oracle's history (solver accuracy).
                let tol = if bound { 1e-7 } else { 1e-9 };
                assert!(
                    (out.worst_case_air_c[k] - reports[1].air_min_c[k]).abs() <= tol,
                    "bound {bound} k {k}: {} vs {}",
                    out.worst_case_air_c[k],
                    reports[1].air_min_c[k]
                );
            }
        }
    }
}

/// The per-step solar scale rewrites the knapsack form's equalities: the
/// plain and substituted forms refuse mode `ddrmpc-lead-cs` with an error
/// (not a panic); the knapsack and generated forms build.
#[test]
fn clear_sky_mode_needs_the_knapsack_forms() {
    let art = ddrmpc_online::encoding::fixture::example_artifact(5);
    let opts = ControllerOptions::default();
    for f in [Formulation::Plain, Formulation::Substituted] {
        match Controller::with_formulation(&art, Mode::DdrmpcLeadCs, opts, f) {
            Err(e) => assert!(e.to_string().contains("knapsack or generated"), "{e}"),
            Ok(_) => panic!("{f:?} accepted mode ddrmpc-lead-cs"),
        }
    }
    for f in [Formulation::Knapsack, Formulation::Generated] {
        Controller::with_formulation(&art, Mode::DdrmpcLeadCs, opts, f).expect("knapsack forms build");
    }
}
