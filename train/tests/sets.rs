//! The fitted uncertainty sets are the polytopes they claim to be (ARCHITECTURE
//! §4.1–4.2), on a real fit of the Chicago site:
//! - f(u) ≤ θ agrees with membership through the lifted LP
//!   min Σ_i α_i 1ᵀt_i s.t. t_i ≥ ±Q(u − u⁽ⁱ⁾), solved with clarabel (its
//!   optimum is f(u)), for random points and every calibration sample;
//! - the support function max_{w∈D} cᵀw, from the lifted primal LP over
//!   (w, t), bounds cᵀu for every member u, and its maximiser is in D;
//! - every calibration sample lies in its set (θ is the maximum score when
//!   N_calib = 45, ε = 0.05, β = 0.10);
//! - the coverage the audit reports equals a direct count over the
//!   evaluation season's samples with an f written here.

use std::path::PathBuf;
use std::sync::OnceLock;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use ddrmpc_online::artifact::SvcSet;
use ddrmpc_train::audit::{audit, AuditSeason};
use ddrmpc_train::fit::{fit, training_samples, FitInputs, FitOptions, Fitted};
use ddrmpc_train::pipeline::{load_site, prepare_site, SiteData};
use ddrmpc_train::samples::{error_samples, ErrorSamples};
use ddrmpc_train::site::Site;
use ddrmpc_train::spec::{default_spec_path, SpecFile};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Relative agreement required of the LP optimum with f(u).
const LP_REL_TOL: f64 = 1e-9;

struct Fixture {
    site: Site,
    data: SiteData,
    spec: SpecFile,
    fitted: Fitted,
    train: ErrorSamples,
    eval: ErrorSamples,
    _work: tempfile::TempDir,
}

/// One real fit with the default options (ν = 0.05, 1000 training and 45
/// calibration samples, ε = 0.05, β = 0.10) and the solar regimes, shared
/// by the tests.
fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let site_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/sites/chicago-ohare.toml");
        let (site, site_file) = load_site(&site_path).expect("Chicago site file");
        let work = tempfile::tempdir().expect("temporary directory");
        let options = FitOptions {
            regimes: true,
            ..FitOptions::default()
        };
        let data = prepare_site(&site, site_file, work.path(), options.horizon).expect("import and forecast");
        let spec = SpecFile::read(&default_spec_path()).expect("spec");
        let inputs = baseline_inputs(&data, &spec);
        let fitted = fit(&site, &inputs, &options).expect("fit");
        let train = training_samples(&site, &inputs, options.horizon).expect("training samples");
        let eval = error_samples(
            &data.observations.rows,
            &data.provider,
            &site,
            &site.eval,
            options.horizon,
        )
        .expect("evaluation samples");
        Fixture {
            site,
            data,
            spec,
            fitted,
            train,
            eval,
            _work: work,
        }
    })
}

/// What a fit on the provider's archive reads.
fn baseline_inputs<'a>(data: &'a SiteData, spec: &'a SpecFile) -> FitInputs<'a> {
    FitInputs {
        site_file: &data.site_file,
        weather_files: &data.weather_files,
        observations: &data.observations,
        forecasts: &data.provider,
        spec,
        post_processing: None,
    }
}

/// A set with its name and the training and evaluation samples of its disturbance.
type NamedSet<'a> = (&'static str, &'a SvcSet, &'a [Vec<f64>], &'a [Vec<f64>]);

fn sets(f: &Fixture) -> [NamedSet<'_>; 2] {
    let s = &f.fitted.artifact.sets;
    [
        ("ambient", &s.ambient, &f.train.ambient, &f.eval.ambient),
        ("solar", &s.solar, &f.train.solar, &f.eval.solar),
    ]
}

/// f(u) written out here: Σ_i α_i Σ_k |(Qu)_k − (Qu⁽ⁱ⁾)_k|.
fn f_direct(set: &SvcSet, u: &[f64]) -> f64 {
    let apply = |v: &[f64]| -> Vec<f64> {
        set.q
            .iter()
            .map(|row| row.iter().zip(v).map(|(a, b)| a * b).sum())
            .collect()
    };
    let z = apply(u);
    set.support_vectors
        .iter()
        .zip(&set.alpha)
        .map(|(sv, a)| a * apply(sv).iter().zip(&z).map(|(x, y)| (x - y).abs()).sum::<f64>())
        .sum()
}

/// The calibration samples of `set` (looked up by their recorded hours).
fn calibration_samples<'a>(f: &Fixture, set: &SvcSet, w: &'a [Vec<f64>]) -> Vec<&'a Vec<f64>> {
    set.calib_hours_utc
        .iter()
        .map(|t| {
            let i = f
                .train
                .decision_hours_utc
                .binary_search(t)
                .expect("calibration hour in the training season");
            &w[i]
        })
        .collect()
}

fn solve_lp(n_var: usize, cost: &[f64], rows: &[(usize, usize, f64)], b: &[f64]) -> (Vec<f64>, f64) {
    let (i, (j, v)): (Vec<usize>, (Vec<usize>, Vec<f64>)) = rows.iter().map(|&(r, c, v)| (r, (c, v))).unzip();
    let a = CscMatrix::new_from_triplets(b.len(), n_var, i, j, v);
    let p = CscMatrix::new(n_var, n_var, vec![0; n_var + 1], Vec::new(), Vec::new());
    let cones = [SupportedConeT::NonnegativeConeT(b.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .max_iter(400)
        .build()
        .expect("clarabel settings");
    let mut solver = DefaultSolver::new(&p, cost, &a, b, &cones, settings).expect("clarabel setup");
    solver.solve();
    let status = solver.solution.status;
    assert!(
        matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "clarabel status {status:?}"
    );
    (solver.solution.x.clone(), solver.solution.obj_val)
}

/// min Σ_i α_i 1ᵀt_i s.t. t_i ≥ Q(u − u⁽ⁱ⁾), t_i ≥ −Q(u − u⁽ⁱ⁾): the lifted
/// representation of f(u), variables t (n_sv × d).
fn lifted_f(set: &SvcSet, u: &[f64]) -> f64 {
    let d = set.dim();
    let n_sv = set.alpha.len();
    let cost: Vec<f64> = set.alpha.iter().flat_map(|&a| std::iter::repeat_n(a, d)).collect();
    let mut rows = Vec::with_capacity(2 * n_sv * d);
    let mut b = Vec::with_capacity(2 * n_sv * d);
    for (i, sv) in set.support_vectors.iter().enumerate() {
        for (k, q_row) in set.q.iter().enumerate() {
            let z: f64 = q_row.iter().zip(u.iter().zip(sv)).map(|(q, (x, y))| q * (x - y)).sum();
            let col = i * d + k;
            // −t ≤ −z and −t ≤ z.
            rows.push((b.len(), col, -1.0));
            b.push(-z);
            rows.push((b.len(), col, -1.0));
            b.push(z);
        }
    }
    solve_lp(n_sv * d, &cost, &rows, &b).1
}

/// max cᵀw over D through the lifted primal LP in (w, t):
/// Qw − t_i ≤ Qu⁽ⁱ⁾, −Qw − t_i ≤ −Qu⁽ⁱ⁾, Σ_i α_i 1ᵀt_i ≤ θ. Returns (h(c), w*).
fn support(set: &SvcSet, c: &[f64]) -> (f64, Vec<f64>) {
    let d = set.dim();
    let n_sv = set.alpha.len();
    let n_var = d + n_sv * d;
    let mut cost = vec![0.0; n_var];
    for (x, &ck) in cost.iter_mut().zip(c) {
        *x = -ck;
    }
    let mut rows = Vec::new();
    let mut b = Vec::new();
    for (i, sv) in set.support_vectors.iter().enumerate() {
        for (k, q_row) in set.q.iter().enumerate() {
            let qsv: f64 = q_row.iter().zip(sv).map(|(q, x)| q * x).sum();
            let t = d + i * d + k;
            for sign in [1.0, -1.0] {
                let r = b.len();
                for (j, &q) in q_row.iter().enumerate() {
                    if q != 0.0 {
                        rows.push((r, j, sign * q));
                    }
                }
                rows.push((r, t, -1.0));
                b.push(sign * qsv);
            }
        }
    }
    let r = b.len();
    for (i, &a) in set.alpha.iter().enumerate() {
        for k in 0..d {
            rows.push((r, d + i * d + k, a));
        }
    }
    b.push(set.theta);
    let (x, obj) = solve_lp(n_var, &cost, &rows, &b);
    (-obj, x[..d].to_vec())
}

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    (0..12).map(|_| uniform(rng)).sum::<f64>() - 6.0
}

/// Random points around the data: a training sample scaled by a factor in
/// [0, 5] plus noise of up to 3 × the data's per-lead spread, so that both
/// members and non-members occur (the sets cover ~99.8 % of the data: points
/// only up to 2 × the samples are nearly all inside).
fn random_points(rng: &mut ChaCha8Rng, w: &[Vec<f64>], n: usize) -> Vec<Vec<f64>> {
    let d = w[0].len();
    let spread: Vec<f64> = (0..d)
        .map(|k| {
            let m = w.iter().map(|u| u[k]).sum::<f64>() / w.len() as f64;
            (w.iter().map(|u| (u[k] - m).powi(2)).sum::<f64>() / w.len() as f64).sqrt()
        })
        .collect();
    (0..n)
        .map(|_| {
            let base = &w[(rng.next_u64() % w.len() as u64) as usize];
            let scale = 5.0 * uniform(rng);
            let noise = 3.0 * uniform(rng);
            (0..d)
                .map(|k| scale * base[k] + noise * spread[k] * normal(rng))
                .collect()
        })
        .collect()
}

#[test]
fn membership_agrees_with_the_lifted_lp() {
    let f = fixture();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    for (name, set, w_train, _) in sets(f) {
        let calib = calibration_samples(f, set, w_train);
        let random = random_points(&mut rng, w_train, 200);
        let (mut inside, mut outside, mut borderline) = (0, 0, 0);
        let mut worst_rel = 0.0_f64;
        for (u, is_calib) in calib
            .iter()
            .map(|u| (u.as_slice(), true))
            .chain(random.iter().map(|u| (u.as_slice(), false)))
        {
            let fu = set.score(u);
            let lp = lifted_f(set, u);
            let rel = (lp - fu).abs() / fu.abs().max(1e-300);
            worst_rel = worst_rel.max(rel);
            assert!(rel <= LP_REL_TOL, "{name}: LP optimum {lp} vs f(u) {fu} (rel {rel:e})");
            if (fu - set.theta).abs() <= LP_REL_TOL * set.theta {
                // Within the LP's accuracy of the boundary (the maximal calibration sample is on it).
                borderline += 1;
                assert!((lp - set.theta).abs() <= 2.0 * LP_REL_TOL * set.theta);
            } else {
                assert_eq!(fu <= set.theta, lp <= set.theta, "{name}: membership differs at {u:?}");
                if fu <= set.theta {
                    inside += 1;
                } else {
                    outside += 1;
                    assert!(!is_calib, "{name}: a calibration sample outside the set");
                }
            }
        }
        println!(
            "{name}: {} calibration + {} random points: {inside} inside, {outside} outside, {borderline} on the boundary; \
             max |LP − f| / f = {worst_rel:.2e}",
            calib.len(),
            random.len()
        );
        // The test is only a test if both sides occur.
        assert!(
            inside >= 50 && outside >= 50,
            "{name}: {inside} inside, {outside} outside"
        );
        assert!(
            borderline >= 1,
            "{name}: the maximal calibration sample is on the boundary"
        );
    }
}

#[test]
fn every_calibration_sample_is_in_its_set() {
    let f = fixture();
    for (name, set, w_train, _) in sets(f) {
        // N_calib = 45, ε = 0.05, β = 0.10: k* = 45, θ is the maximum (Eq. 9).
        assert_eq!(set.n_calib, 45);
        assert_eq!(set.order_statistic_k, set.n_calib, "{name}");
        let calib = calibration_samples(f, set, w_train);
        let scores: Vec<f64> = calib.iter().map(|u| set.score(u)).collect();
        let max = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(set.theta, max, "{name}: θ is not the maximal calibration score");
        assert!(scores.iter().all(|&s| s <= set.theta), "{name}");
        // The same with the f written here (independent evaluation order).
        for u in &calib {
            let s = f_direct(set, u);
            assert!(s <= set.theta * (1.0 + 1e-12), "{name}: {s} > θ {}", set.theta);
        }
        println!("{name}: all 45 calibration samples inside; θ = {}", set.theta);
    }
}

#[test]
fn support_function_bounds_every_member() {
    let f = fixture();
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    for (name, set, w_train, w_eval) in sets(f) {
        let mut points: Vec<&Vec<f64>> = calibration_samples(f, set, w_train);
        let random = random_points(&mut rng, w_train, 200);
        points.extend(random.iter());
        points.extend(w_eval.iter());
        let members: Vec<&Vec<f64>> = points.into_iter().filter(|u| set.score(u) <= set.theta).collect();
        let d = set.dim();
        let mut separated = 0;
        for _ in 0..20 {
            let c: Vec<f64> = (0..d).map(|_| normal(&mut rng)).collect();
            let (h, w_star) = support(set, &c);
            let dot = |u: &[f64]| c.iter().zip(u).map(|(a, b)| a * b).sum::<f64>();
            // The maximiser is in D and attains h.
            assert!(
                set.score(&w_star) <= set.theta * (1.0 + 1e-7),
                "{name}: f(w*) = {} > θ = {}",
                set.score(&w_star),
                set.theta
            );
            assert!((dot(&w_star) - h).abs() <= 1e-7 * h.abs().max(1.0));
            let slack = 1e-7 * h.abs().max(1.0);
            let best = members.iter().map(|u| dot(u)).fold(f64::NEG_INFINITY, f64::max);
            assert!(best <= h + slack, "{name}: member with cᵀu = {best} > h(c) = {h}");
            // A random point beyond h is certified outside D: check f agrees.
            for u in &random {
                if dot(u) > h + slack {
                    separated += 1;
                    assert!(set.score(u) > set.theta, "{name}: a separated point has f ≤ θ");
                }
            }
        }
        println!(
            "{name}: 20 directions, {} members checked against h(c), {separated} (point, direction) separations of non-members",
            members.len()
        );
        assert!(members.len() > 1000, "{name}: only {} members", members.len());
        assert!(separated > 0, "{name}: no random point was separated by any direction");
    }
}

/// Clear-sky irradiance of the hour starting at `hour` written out here:
/// 990 · sin(mean elevation) − 30, clipped at 0.
fn r0_direct(hour: i64, lat: f64, lon: f64) -> f64 {
    let elev = 0.5
        * (ddrmpc_online::solar::elevation_deg(hour, lat, lon)
            + ddrmpc_online::solar::elevation_deg(hour + 3600, lat, lon));
    (990.0 * elev.to_radians().sin() - 30.0).max(0.0)
}

/// The regime of each decision hour, classified here: dark when R0 < the
/// sun threshold, clear when the forecast of the hour is at least the clear
/// fraction of R0, else cloudy (0, 1, 2 in `SolarRegime::ALL` order).
fn regimes_direct(samples: &ErrorSamples, lat: f64, lon: f64, sun_min: f64, clear_min: f64) -> Vec<usize> {
    samples
        .decision_hours_utc
        .iter()
        .zip(&samples.forecast_solar_w_m2)
        .map(|(&t, f)| {
            let r0 = r0_direct(t, lat, lon);
            if r0 < sun_min {
                0
            } else if f[0].max(0.0) >= clear_min * r0 {
                1
            } else {
                2
            }
        })
        .collect()
}

/// r_k = w_k / max(R0(t + k), floor) written out here.
fn clear_sky_direct(samples: &ErrorSamples, lat: f64, lon: f64, floor: f64) -> Vec<Vec<f64>> {
    samples
        .solar
        .iter()
        .zip(&samples.decision_hours_utc)
        .map(|(w, &t)| {
            (0..w.len())
                .map(|k| w[k] / r0_direct(t + 3600 * k as i64, lat, lon).max(floor))
                .collect()
        })
        .collect()
}

/// Every regime of the context-conditioned solar sets, on the evaluation
/// season: the audit's coverage per prefix equals a direct count over the
/// hours this test classifies into the regime, every training and
/// calibration hour of a regime's set lies in that regime, and the
/// recomputation checks pass. A fallback regime (too few samples) reports
/// the pooled set's coverage on its hours, counted here too.
fn check_regimes_against_direct_counts(f: &Fixture, fitted: &Fitted) -> usize {
    let art = &fitted.artifact;
    let report = audit(
        art,
        &f.site,
        &f.data.observations.rows,
        &f.data.provider,
        AuditSeason::Eval,
    )
    .expect("audit");
    let reg = art.sets.solar_regimes.as_ref().expect("the fit writes the regimes");
    let pooled = art.sets.solar_clear_sky.as_ref().expect("pooled clear-sky set");
    let (lat, lon) = (f.site.latitude_deg, f.site.longitude_deg);
    let eval_of = regimes_direct(&f.eval, lat, lon, reg.sun_min_w_m2, reg.clear_index_min);
    let train_of = regimes_direct(&f.train, lat, lon, reg.sun_min_w_m2, reg.clear_index_min);
    assert_eq!(report.solar_regimes.len(), 3);
    let mut fallbacks = 0;
    for (g, (entry, audited)) in reg.regimes.iter().zip(&report.solar_regimes).enumerate() {
        assert_eq!(
            entry.season_hours,
            train_of.iter().filter(|&&x| x == g).count(),
            "{}",
            entry.name
        );
        let rows: Vec<usize> = (0..f.eval.len()).filter(|&i| eval_of[i] == g).collect();
        assert_eq!(audited.measured_hours, rows.len(), "{}", entry.name);
        for c in audited.checks.iter().chain(audited.set.iter().flat_map(|s| &s.checks)) {
            assert!(
                c.ok || c.name.starts_with("coverage of"),
                "{}: {}: {}",
                entry.name,
                c.name,
                c.detail
            );
        }
        let (set, floor, coverages): (&SvcSet, f64, Vec<(usize, usize)>) = match (&entry.set, &audited.set) {
            (Some(cs), Some(sa)) => {
                for t in cs.set.calib_hours_utc.iter().chain(&cs.set.train_hours_utc) {
                    let i = f.train.decision_hours_utc.binary_search(t).expect("hour has a sample");
                    assert_eq!(train_of[i], g, "{}: hour {t} outside the regime", entry.name);
                }
                (
                    &cs.set,
                    cs.floor_w_m2,
                    sa.prefixes
                        .iter()
                        .map(|p| (p.coverage.samples, p.coverage.inside))
                        .collect(),
                )
            }
            (None, None) => {
                fallbacks += 1;
                assert!(!entry.fallback_reason.is_empty());
                assert_eq!(audited.fallback_reason, entry.fallback_reason);
                (
                    &pooled.set,
                    pooled.floor_w_m2,
                    audited
                        .pooled_prefix_coverage
                        .iter()
                        .map(|c| (c.samples, c.inside))
                        .collect(),
                )
            }
            _ => panic!("{}: the artifact and the audit disagree on the set", entry.name),
        };
        let r_eval = clear_sky_direct(&f.eval, lat, lon, floor);
        assert_eq!(coverages.len(), set.prefixes.len());
        for (leads, &(samples, inside)) in (1..=set.prefixes.len()).zip(&coverages) {
            let view = set.prefix_set(leads);
            let direct = rows
                .iter()
                .filter(|&&i| f_direct(&view, &r_eval[i][..leads]) <= view.theta)
                .count();
            assert_eq!(
                (samples, inside),
                (rows.len(), direct),
                "{}, first {leads} leads",
                entry.name
            );
            println!(
                "regime {}, first {leads} leads: audit {inside}/{samples}, direct {direct}/{}",
                entry.name,
                rows.len()
            );
        }
    }
    fallbacks
}

#[test]
fn audit_counts_each_regime_directly() {
    let f = fixture();
    check_regimes_against_direct_counts(f, &f.fitted);
}

/// With one sample a day (the `daily` design), the Chicago "sun, forecast
/// clear" regime has fewer calibration samples than the rule needs at
/// ε = 0.05, β = 0.10: it must fall back to the pooled set and say why, and
/// the audit must count the pooled set on that regime's hours.
#[test]
fn a_regime_with_too_few_samples_falls_back_to_the_pooled_set() {
    let f = fixture();
    let inputs = baseline_inputs(&f.data, &f.spec);
    let options = FitOptions {
        calibration: ddrmpc_train::calibrate::CalibrationDesign::Daily,
        regimes: true,
        ..FitOptions::default()
    };
    let fitted = fit(&f.site, &inputs, &options).expect("daily fit");
    let reg = fitted.artifact.sets.solar_regimes.as_ref().unwrap();
    let clear = &reg.regimes[1];
    assert!(
        clear.set.is_none(),
        "the clear regime has a set: {:?}",
        clear.fallback_reason
    );
    assert!(
        clear.fallback_reason.contains("needs N_calib"),
        "{}",
        clear.fallback_reason
    );
    assert!(reg.regimes[0].set.is_some() && reg.regimes[2].set.is_some());
    assert_eq!(check_regimes_against_direct_counts(f, &fitted), 1);
}

#[test]
fn audit_coverage_equals_a_direct_count() {
    let f = fixture();
    let report = audit(
        &f.fitted.artifact,
        &f.site,
        &f.data.observations.rows,
        &f.data.provider,
        AuditSeason::Eval,
    )
    .expect("audit");
    // Every recomputation and rule check passes. A coverage check may fail
    // (each of the 15 set and prefix statements holds with confidence 1 − β
    // = 0.9 on its own); its verdict is checked against the direct count below.
    let cs_report = report
        .solar_clear_sky
        .as_ref()
        .expect("the fit writes the clear-sky-unit set");
    for c in report
        .checks
        .iter()
        .chain(&report.ambient.checks)
        .chain(&report.solar.checks)
        .chain(&cs_report.checks)
    {
        assert!(
            c.ok || c.name.starts_with("coverage of"),
            "{}: {}\n{report}",
            c.name,
            c.detail
        );
    }
    let all_ok = report
        .checks
        .iter()
        .chain(&report.ambient.checks)
        .chain(&report.solar.checks)
        .chain(&cs_report.checks)
        .all(|c| c.ok);
    assert_eq!(report.passed, all_ok);
    let n = f.eval.len();
    // The clear-sky-unit samples written out here: r_k = w_k / max(R0, floor).
    let cs = f.fitted.artifact.sets.solar_clear_sky.as_ref().unwrap();
    let (lat, lon) = (f.site.latitude_deg, f.site.longitude_deg);
    let r_eval: Vec<Vec<f64>> = f
        .eval
        .solar
        .iter()
        .zip(&f.eval.decision_hours_utc)
        .map(|(w, &t)| {
            (0..w.len())
                .map(|k| w[k] / r0_direct(t + 3600 * k as i64, lat, lon).max(cs.floor_w_m2))
                .collect()
        })
        .collect();
    for leads in 1..=cs.set.prefixes.len() {
        let view = cs.set.prefix_set(leads);
        let inside = r_eval
            .iter()
            .filter(|r| f_direct(&view, &r[..leads]) <= view.theta)
            .count();
        let c = &cs_report.prefixes[leads - 1].coverage;
        assert_eq!(
            (c.samples, c.inside),
            (n, inside),
            "clear-sky units, first {leads} leads"
        );
        let verdict = cs_report
            .checks
            .iter()
            .find(|c| c.name.contains(&format!("first {leads} leads")) && c.name.starts_with("coverage of"))
            .map(|c| c.ok);
        if let Some(ok) = verdict {
            assert_eq!(ok, c.ci_high >= 1.0 - cs.set.epsilon, "verdict of prefix {leads}");
        }
        println!(
            "clear-sky units, first {leads} leads: audit {}/{n}, direct {inside}/{n}",
            c.inside
        );
    }
    let mut joint = vec![true; n];
    let named = sets(f);
    for ((name, set, _, w_eval), reported) in named.into_iter().zip([&report.ambient, &report.solar]) {
        assert_eq!(w_eval.len(), n);
        let mut inside = 0;
        let mut closest = f64::INFINITY;
        for (i, u) in w_eval.iter().enumerate() {
            let s = f_direct(set, u);
            closest = closest.min((s - set.theta).abs() / set.theta);
            if s <= set.theta {
                inside += 1;
            } else {
                joint[i] = false;
            }
        }
        // A sample within rounding of θ could count either way; there is none.
        assert!(closest > 1e-12, "{name}: a sample within {closest:e} of θ");
        let c = &reported.coverage;
        assert_eq!((c.samples, c.inside), (n, inside), "{name}");
        assert_eq!(c.fraction, inside as f64 / n as f64);
        assert!(c.ci_low <= c.fraction && c.fraction <= c.ci_high);
        println!(
            "{name}: audit coverage {}/{} = {:.4} (CI {:.4} .. {:.4}), direct count {inside}/{n}",
            c.inside, c.samples, c.fraction, c.ci_low, c.ci_high
        );
    }
    let joint_inside = joint.iter().filter(|&&b| b).count();
    assert_eq!((report.joint.samples, report.joint.inside), (n, joint_inside));
    println!("joint: audit {}/{}, direct {joint_inside}/{n}", report.joint.inside, n);
}

#[test]
fn smo_matches_clarabel_on_real_samples() {
    use ddrmpc_train::svc::{fit_svc, reference, wgik, SmoSettings, ALPHA_TOL};
    let f = fixture();
    let options = FitOptions::default();
    for (name, w) in [("ambient", &f.train.ambient), ("solar", &f.train.solar)] {
        // Every 14th hour: 300 samples spread over the season.
        let samples: Vec<Vec<f64>> = w.iter().step_by(14).take(300).cloned().collect();
        assert_eq!(samples.len(), 300);
        let model = fit_svc(&samples, options.nu, SmoSettings::default()).expect("SMO fit");
        let z: Vec<Vec<f64>> = samples.iter().map(|u| wgik::apply(&model.q, u)).collect();
        let dist = wgik::distance_matrix(&z);
        let n = samples.len();
        let c_box = 1.0 / (n as f64 * options.nu);
        let qp = reference::solve_with_clarabel(&dist, n, c_box, model.l.iter().sum()).expect("clarabel");
        let rel = (model.objective - qp.objective).abs() / qp.objective.abs();
        assert!(
            rel <= 1e-6,
            "{name}: SMO {} vs clarabel {}",
            model.objective,
            qp.objective
        );
        // The QP is strictly convex (K positive definite): one optimum, so the
        // same support vectors. Clarabel's α are interior-point values: a
        // zero is ~1e-10·C, so compare at a threshold between the two scales.
        let threshold = 1e-4 * c_box;
        let from_qp: Vec<usize> = (0..n).filter(|&i| qp.alpha[i] > threshold).collect();
        let from_smo: Vec<usize> = model
            .sv_index
            .iter()
            .zip(&model.alpha)
            .filter(|(_, &a)| a > threshold)
            .map(|(&i, _)| i)
            .collect();
        let tiny_smo = model.alpha.len() - from_smo.len();
        assert_eq!(from_qp, from_smo, "{name}: SV sets differ");
        let max_alpha_diff = model
            .sv_index
            .iter()
            .zip(&model.alpha)
            .map(|(&i, &a)| (a - qp.alpha[i]).abs() / c_box)
            .fold(0.0_f64, f64::max);
        println!(
            "{name}: N = {n}, SMO {:.12} vs clarabel {:.12} (rel {rel:.1e}), {} SV in both \
             ({} SMO SV below 1e-4 C), max |Δα|/C = {max_alpha_diff:.1e}, SV tol {ALPHA_TOL:e}·C",
            model.objective,
            qp.objective,
            from_smo.len(),
            tiny_smo
        );
    }
}

#[test]
fn kkt_conditions_hold_on_the_full_size_real_fit() {
    let f = fixture();
    let summaries = [&f.fitted.ambient, &f.fitted.solar];
    for ((name, set, w_train, _), summary) in sets(f).into_iter().zip(summaries) {
        assert_eq!(set.n_train, 1000);
        let c_box = 1.0 / (set.n_train as f64 * set.nu);
        let theta = summary.theta_train;
        let slack = 1e-6 * theta;
        let (mut inside, mut boundary, mut outliers) = (0, 0, 0);
        for &t in &set.train_hours_utc {
            let i = f.train.decision_hours_utc.binary_search(&t).expect("training hour");
            let u = &w_train[i];
            let s = set.score(u);
            // The largest α among support vectors with these coordinates (0 if
            // none): copies of a sample share f, so the KKT condition of the
            // copy with the largest α binds them all.
            let alpha = set
                .support_vectors
                .iter()
                .zip(&set.alpha)
                .filter(|(sv, _)| sv.as_slice() == u.as_slice())
                .map(|(_, &a)| a)
                .fold(0.0_f64, f64::max);
            if alpha == 0.0 {
                inside += 1;
                assert!(s <= theta + slack, "{name}: non-SV with f {s} > θ_train {theta}");
            } else if alpha < c_box * (1.0 - 1e-6) {
                boundary += 1;
                assert!(
                    (s - theta).abs() <= slack,
                    "{name}: boundary SV with f {s} vs θ_train {theta}"
                );
            } else {
                outliers += 1;
                assert!(s >= theta - slack, "{name}: outlier with f {s} < θ_train {theta}");
            }
        }
        println!(
            "{name}: KKT on N = 1000: {inside} inside (f ≤ θ_train), {boundary} on the boundary, {outliers} at the bound; \
             θ_train {theta:.6}, SMO KKT gap {:.1e}",
            summary.kkt_gap
        );
        assert!(boundary >= 1);
    }
}
