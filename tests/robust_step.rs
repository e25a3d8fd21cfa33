//! The robust step with REAL fitted sets: `ddrmpc-train fit` on the Chicago
//! O'Hare site (NOAA ISD-Lite 2016) and on the NYC JFK site (LCD + NSRDB
//! 2017), baseline forecaster, then hours spread over each evaluation season: the state moves by the DDRMPC decision
//! under the observed weather, the real forecasts feed the controllers. For
//! every solved DDRMPC and RMPC policy the independent worst case (primal LPs
//! over the sets; lead-aware mode: over the sets of the leads each quantity
//! depends on) must meet every floor (up to the reported slack) and input
//! bound to 1e-6, and the plain (λ, μ) LP must give the production LP's
//! optimum (knapsack form with piece generation) to 1e-6 relative; steps with slack in use (ρ-weighted objective,
//! looser effective solver accuracy) are held to 1e-5.

use std::path::{Path, PathBuf};

use ddrmpc_e2e::{fit_quick, fit_with, workspace_root};
use ddrmpc_online::artifact::{Artifact, ValidArtifact};
use ddrmpc_online::encoding::validate;
use ddrmpc_online::lp::Formulation;
use ddrmpc_online::step::{oracle_set, Controller, ControllerOptions, Mode, Status, StepInput};
use ddrmpc_online::worst_case::{WorstCase, WorstCaseReport};
use ddrmpc_train::formats::{ForecastArchive, Observations};
use ddrmpc_train::samples::{error_samples, ErrorSamples};
use ddrmpc_train::site::Site;

fn site_file(name: &str) -> PathBuf {
    workspace_root().join("data/sites").join(name)
}

/// Fit an artifact into `dir` (`fit_quick`); returns it with the evaluation-season samples.
fn fitted(dir: &Path, site_path: PathBuf) -> (ValidArtifact, ErrorSamples, Site) {
    let (out, work) = fit_quick(&site_path, dir);
    loaded(out, work, site_path)
}

fn loaded(out: PathBuf, work: PathBuf, site_path: PathBuf) -> (ValidArtifact, ErrorSamples, Site) {
    let artifact = ddrmpc_online::encoding::load(&out).expect("load the fitted artifact");
    let site = Site::load(&site_path).expect("site file");
    let observations = Observations::read(&work.join("observations.csv")).expect("observations");
    let forecasts = ForecastArchive::read(&work.join("forecasts.csv")).expect("forecast archive");
    let samples = error_samples(&observations.rows, &forecasts, &site, &site.eval, artifact.horizon)
        .expect("evaluation-season samples");
    (artifact, samples, site)
}

/// The state after decision hour `s` under the observed weather
/// (forecast + error) with `heating_w` applied.
fn observed_step(art: &Artifact, samples: &ErrorSamples, s: usize, x: &[f64], heating_w: f64) -> Vec<f64> {
    let v = [
        samples.forecast_solar_w_m2[s][0] + samples.solar[s][0],
        samples.forecast_ambient_c[s][0] + samples.ambient[s][0],
        art.site.ground_c,
    ];
    art.model.step(x, heating_w, &v)
}

fn floors(art: &Artifact, t_utc: i64) -> Vec<f64> {
    (1..=art.horizon as i64)
        .map(|k| art.schedule.floor_c(t_utc + 3600 * k))
        .collect()
}

/// The step input of decision hour `s` from state `x` with the real
/// forecasts and the floors `fl` of that hour.
fn sample_input<'a>(samples: &'a ErrorSamples, s: usize, x: &'a [f64], fl: &'a [f64]) -> StepInput<'a> {
    StepInput {
        time_utc: samples.decision_hours_utc[s],
        x0_c: x,
        forecast_ambient_c: &samples.forecast_ambient_c[s],
        forecast_solar_w_m2: &samples.forecast_solar_w_m2[s],
        floors_c: fl,
    }
}

#[test]
fn robust_policies_hold_over_real_fitted_sets_chicago() {
    check_site("chicago-ohare.toml");
}

#[test]
fn robust_policies_hold_over_real_fitted_sets_nyc() {
    check_site("nyc-jfk.toml");
}

fn check_site(name: &str) {
    let dir = tempfile::tempdir().expect("temp dir");
    let (art, samples, _site) = fitted(dir.path(), site_file(name));
    let h = art.horizon;
    assert!(art.sets.ambient.support_vectors.len() >= 5 && art.sets.solar.support_vectors.len() >= 5);
    let opts = ControllerOptions::default();
    let modes = [Mode::Ddrmpc, Mode::DdrmpcLead, Mode::Rmpc { omega: 3.0 }];
    let mut controllers: Vec<Controller> = modes
        .iter()
        .map(|&m| Controller::new(&art, m, opts).expect("controller"))
        .collect();
    // The plain (λ, μ) reference of each SVC mode.
    let mut plain: Vec<Controller> = [Mode::Ddrmpc, Mode::DdrmpcLead]
        .iter()
        .map(|&m| Controller::with_formulation(&art, m, opts, Formulation::Plain).expect("plain LP"))
        .collect();
    let mut oracles: Vec<WorstCase> = modes
        .iter()
        .map(|&m| {
            let set = oracle_set(&art, m);
            WorstCase::new(&art.model, h, art.site.ground_c, art.u_max_w, set, true).expect("oracle")
        })
        .collect();
    let mut report = WorstCaseReport {
        air_min_c: vec![],
        u_min_w: vec![],
        u_max_w: vec![],
    };
    // Closed loop under DDRMPC from 20 °C, over hours spread through January
    // and a sunny spring stretch, checking every mode at the states reached.
    let n = art.model.n_states();
    let mut x = vec![20.0; n];
    let picks: Vec<usize> = (0..samples.decision_hours_utc.len()).step_by(97).take(12).collect();
    let mut checked = 0;
    for &s in &picks {
        let t = samples.decision_hours_utc[s];
        let (amb, sol) = (&samples.forecast_ambient_c[s], &samples.forecast_solar_w_m2[s]);
        let fl = floors(&art, t);
        let input = sample_input(&samples, s, &x, &fl);
        let mut applied = 0.0;
        for (ci, ctl) in controllers.iter_mut().enumerate() {
            let out = ctl.step(&input);
            assert!(out.status != Status::Fallback, "{:?} fell back at {t}", modes[ci]);
            oracles[ci]
                .evaluate(&x, amb, sol, &out.policy, true, &mut report)
                .expect("worst case");
            // Soft steps (slack in use, ρ-weighted objective) to 1e-5 K.
            let tol = if out.status == Status::Optimal { 1e-6 } else { 1e-5 };
            #[allow(clippy::needless_range_loop)] // k is also the lead printed in the message
            for k in 0..h {
                assert!(
                    report.air_min_c[k] + out.max_slack_k >= fl[k] - tol,
                    "{:?} t={t} k={}: worst air {} + slack {} < floor {}",
                    modes[ci],
                    k + 1,
                    report.air_min_c[k],
                    out.max_slack_k,
                    fl[k]
                );
                assert!(
                    report.u_min_w[k] >= -1e-6 * art.u_max_w,
                    "{:?} u_{k} min {}",
                    modes[ci],
                    report.u_min_w[k]
                );
                assert!(
                    report.u_max_w[k] <= art.u_max_w * (1.0 + 1e-6),
                    "{:?} u_{k} max {}",
                    modes[ci],
                    report.u_max_w[k]
                );
            }
            if ci == 0 {
                applied = out.heating_w;
            }
            if ci < plain.len() {
                let reference = plain[ci].step(&input);
                assert!(reference.status != Status::Fallback);
                let rel = (reference.objective_kwh - out.objective_kwh).abs() / out.objective_kwh.abs().max(1.0);
                assert!(
                    rel <= tol,
                    "{name}: plain {} vs generated {}",
                    reference.objective_kwh,
                    out.objective_kwh
                );
            }
            checked += 1;
        }
        // Plant: the true disturbance is forecast + error.
        x = observed_step(&art, &samples, s, &x, applied);
    }
    assert_eq!(checked, modes.len() * picks.len());
}

/// Small sets (the ε = 0.2 frontier point, recalibrated from the stored
/// scores) in a closed loop over consecutive hours. Slots gathered by one
/// hour could leave the next hour's slot LP unbounded (a robust row made
/// vacuous along a ray of growing η): before the per-hour reseed and the
/// re-spread on an unbounded solve, the all-pieces LP decided 20 of these
/// 72 hours. Each mechanism alone must keep generation exact, and every
/// answer must be the all-pieces LP's optimum.
#[test]
fn piece_generation_stays_exact_with_small_sets_over_consecutive_hours() {
    let dir = tempfile::tempdir().expect("temp dir");
    // The default fit (`run`'s).
    let site = site_file("chicago-ohare.toml");
    let (out, work) = fit_with(&site, dir.path(), &[]);
    let (art, samples, _site) = loaded(out, work, site);
    let art = ddrmpc_train::simulate::strategies::with_epsilon(&art, 0.2).expect("ε = 0.2");
    let art = validate(art).expect("the re-calibrated artifact validates");
    let opts = ControllerOptions {
        worst_case_report: false,
        ..ControllerOptions::default()
    };
    let mut all_pieces =
        Controller::with_formulation(&art, Mode::Ddrmpc, opts, Formulation::Knapsack).expect("all-pieces LP");
    for reseed in [true, false] {
        let mut generated = Controller::new(&art, Mode::Ddrmpc, opts).expect("controller");
        generated.set_piece_reseed(reseed);
        let n = art.model.n_states();
        let mut x = vec![20.0; n];
        let (mut full, mut steps) = (0, 0);
        for s in 0..72 {
            let t = samples.decision_hours_utc[s];
            let fl = floors(&art, t);
            let input = sample_input(&samples, s, &x, &fl);
            let out = generated.step(&input);
            assert!(out.status != Status::Fallback, "fell back at {t}");
            let reference = all_pieces.step(&input);
            let tol = if out.status == Status::Optimal { 1e-6 } else { 1e-5 };
            let rel = (reference.objective_kwh - out.objective_kwh).abs() / out.objective_kwh.abs().max(1.0);
            assert!(
                rel <= tol,
                "reseed {reseed}, t={t}: all pieces {} vs generated {}",
                reference.objective_kwh,
                out.objective_kwh
            );
            let (_, used_full) = generated.piece_generation().expect("generated form");
            full += usize::from(used_full);
            steps += 1;
            x = observed_step(&art, &samples, s, &x, out.heating_w);
        }
        assert!(
            full <= steps / 20,
            "reseed {reseed}: the all-pieces LP decided {full} of {steps} consecutive hours"
        );
    }
}

/// The solar set in irradiance units at decision hour `t`: the artifact's
/// clear-sky-unit set mapped by w = diag(n(t)) r (support vectors times n,
/// every Q's columns over n, θ unchanged), as the pooled solar set of a
/// plain artifact.
fn clear_sky_set_at_hour(art: &Artifact, t: i64) -> Artifact {
    let cs = art.sets.solar_clear_sky.as_ref().expect("clear-sky-unit set");
    let (lat, lon) = (art.site.latitude_deg, art.site.longitude_deg);
    let n: Vec<f64> = (0..art.horizon as i64)
        .map(|k| ddrmpc_online::solar::clear_sky_normaliser_w_m2(t + 3600 * k, lat, lon, cs.floor_w_m2))
        .collect();
    let mut set = cs.set.clone();
    for sv in set.support_vectors.iter_mut() {
        for (v, nk) in sv.iter_mut().zip(&n) {
            *v *= nk;
        }
    }
    let over_n = |q: &mut Vec<Vec<f64>>| {
        for row in q.iter_mut() {
            for (v, nk) in row.iter_mut().zip(&n) {
                *v /= nk;
            }
        }
    };
    over_n(&mut set.q);
    for p in set.prefixes.iter_mut() {
        over_n(&mut p.q);
    }
    let mut out = art.clone();
    out.sets.solar = set;
    out.sets.solar_clear_sky = None;
    out
}

/// Mode `ddrmpc-lead-cs` rewrites its LP's solar scale every hour; the same
/// hour posed as a static lead-aware LP over the set mapped to irradiance
/// (a fresh controller per hour, all pieces written) must have the same
/// optimum, and the independent worst case over the mapped sets must equal
/// the controller's own report and meet every floor and input bound. NYC
/// (NSRDB irradiance), 40 consecutive January hours: two sunrises and sunsets.
#[test]
fn clear_sky_sets_equal_static_sets_mapped_to_the_hour() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (art, samples, _site) = fitted(dir.path(), site_file("nyc-jfk.toml"));
    let h = art.horizon;
    let opts = ControllerOptions::default();
    let mut cs = Controller::new(&art, Mode::DdrmpcLeadCs, opts).expect("clear-sky controller");
    let n = art.model.n_states();
    let mut x = vec![20.0; n];
    let mut report = WorstCaseReport {
        air_min_c: vec![],
        u_min_w: vec![],
        u_max_w: vec![],
    };
    let (mut sunlit, mut with_feedback) = (0, 0);
    for s in 0..40 {
        let t = samples.decision_hours_utc[s];
        let (amb, sol) = (&samples.forecast_ambient_c[s], &samples.forecast_solar_w_m2[s]);
        let fl = floors(&art, t);
        let input = sample_input(&samples, s, &x, &fl);
        let out = cs.step(&input);
        assert!(out.status != Status::Fallback, "fell back at {t}");
        let mapped = clear_sky_set_at_hour(&art, t);
        let mapped = validate(mapped).expect("the mapped artifact validates");
        let reference = Controller::with_formulation(&mapped, Mode::DdrmpcLead, opts, Formulation::Knapsack)
            .expect("static controller")
            .step(&input);
        let tol = if out.status == Status::Optimal { 1e-6 } else { 1e-5 };
        let rel = (reference.objective_kwh - out.objective_kwh).abs() / out.objective_kwh.abs().max(1.0);
        assert!(
            rel <= tol,
            "t={t}: static {} vs per-step scale {}",
            reference.objective_kwh,
            out.objective_kwh
        );
        let mut oracle = WorstCase::new(
            &mapped.model,
            h,
            mapped.site.ground_c,
            mapped.u_max_w,
            oracle_set(&mapped, Mode::DdrmpcLead),
            true,
        )
        .expect("oracle");
        oracle
            .evaluate(&x, amb, sol, &out.policy, true, &mut report)
            .expect("worst case");
        assert!(out.worst_case_ok, "t={t}: no report");
        for (k, &floor) in fl.iter().enumerate() {
            let air = report.air_min_c[k];
            assert!(
                (air - out.worst_case_air_c[k]).abs() <= 1e-6,
                "t={t}, k={k}: mapped oracle {air} vs the controller's report {}",
                out.worst_case_air_c[k]
            );
            assert!(
                air >= floor - out.max_slack_k - 1e-6,
                "t={t}, k={k}: {air} below the floor {floor}"
            );
            assert!(report.u_min_w[k] >= -1e-6 * art.u_max_w && report.u_max_w[k] <= art.u_max_w * (1.0 + 1e-6));
        }
        sunlit += usize::from(sol.iter().any(|&v| v > 0.0));
        with_feedback += usize::from(out.policy.m.iter().flatten().any(|v| v.abs() > 1e-9));
        x = observed_step(&art, &samples, s, &x, out.heating_w);
    }
    assert!(sunlit >= 10, "only {sunlit} hours with forecast sun");
    assert!(
        with_feedback >= 10,
        "only {with_feedback} hours used disturbance feedback"
    );
}

/// Mode `ddrmpc-regime` decides each hour with the lead-aware clear-sky
/// controller of that hour's regime: for 72 consecutive NYC hours (three
/// January days: nights, and sunlit hours under clear and cloudy forecasts)
/// the regime it reports must be the one this test classifies from the
/// hour and its forecast, and its optimum must equal that of a
/// `ddrmpc-lead-cs` controller built on the artifact with the regime's set
/// as its clear-sky set (1e-6 relative). Then the clear regime is made to
/// fall back: its hours must be decided by the pooled set and say so.
#[test]
fn regime_controller_uses_the_set_of_each_hours_regime() {
    use ddrmpc_online::solar::{clear_sky_w_m2, hour_mean_elevation_deg, SolarRegime};
    let dir = tempfile::tempdir().expect("temp dir");
    let site_path = site_file("nyc-jfk.toml");
    let (out, work) = fit_with(
        &site_path,
        dir.path(),
        &["--max-train", "300", "--seed", "7", "--regimes"],
    );
    let (art, samples, site) = loaded(out, work, site_path);
    let reg = art.sets.solar_regimes.clone().expect("the fit writes the regimes");
    assert!(
        reg.regimes.iter().all(|g| g.set.is_some()),
        "NYC: every regime has its own set"
    );
    let opts = ControllerOptions::default();
    let with_set = |cs: Option<&ddrmpc_online::artifact::ClearSkySet>| {
        let mut a = art.artifact().clone();
        if let Some(cs) = cs {
            a.sets.solar_clear_sky = Some(cs.clone());
        }
        a.sets.solar_regimes = None;
        let a = validate(a).expect("one regime's artifact validates");
        Controller::new(&a, Mode::DdrmpcLeadCs, opts).expect("lead-cs controller")
    };
    let mut fell_back = art.artifact().clone();
    {
        let clear = &mut fell_back.sets.solar_regimes.as_mut().unwrap().regimes[1];
        clear.set = None;
        clear.fallback_reason = "made to fall back by the test".into();
    }
    let fell_back = validate(fell_back).expect("the fallen-back artifact validates");
    for (artifact, clear_has_set) in [(&art, true), (&fell_back, false)] {
        let mut regime = Controller::new(artifact, Mode::DdrmpcRegime, opts).expect("regime controller");
        assert_eq!(regime.regime_lp_dims().len(), 3);
        let mut references: Vec<Controller> = reg
            .regimes
            .iter()
            .map(|g| {
                with_set(if g.name == SolarRegime::Clear.name() && !clear_has_set {
                    None
                } else {
                    g.set.as_ref()
                })
            })
            .collect();
        let n = art.model.n_states();
        let mut x = vec![20.0; n];
        let mut seen = [0usize; 3];
        for s in 0..72 {
            let t = samples.decision_hours_utc[s];
            let fl = floors(&art, t);
            let input = sample_input(&samples, s, &x, &fl);
            let r0 = clear_sky_w_m2(hour_mean_elevation_deg(t, site.latitude_deg, site.longitude_deg));
            let expected = if r0 < reg.sun_min_w_m2 {
                0
            } else if samples.forecast_solar_w_m2[s][0].max(0.0) >= reg.clear_index_min * r0 {
                1
            } else {
                2
            };
            seen[expected] += 1;
            let out = regime.step(&input);
            assert!(out.status != Status::Fallback, "fell back at {t}");
            let (g, own) = regime.last_regime().expect("a regime after a step");
            assert_eq!(g.index(), expected, "t={t}: regime {}", g.name());
            assert_eq!(own, expected != 1 || clear_has_set, "t={t}: own set");
            let reference = references[expected].step(&input);
            let tol = if out.status == Status::Optimal { 1e-6 } else { 1e-5 };
            let rel = (reference.objective_kwh - out.objective_kwh).abs() / out.objective_kwh.abs().max(1.0);
            assert!(
                rel <= tol,
                "t={t}, regime {}: reference {} vs regime mode {}",
                g.name(),
                reference.objective_kwh,
                out.objective_kwh
            );
            assert!(out.worst_case_ok, "t={t}: no worst-case report");
            for (k, &floor) in fl.iter().enumerate() {
                assert!(
                    out.worst_case_air_c[k] >= floor - out.max_slack_k - 1e-6,
                    "t={t}, k={k}"
                );
            }
            x = observed_step(&art, &samples, s, &x, out.heating_w);
        }
        assert!(seen.iter().all(|&c| c >= 3), "regimes seen in 72 hours: {seen:?}");
    }
}
