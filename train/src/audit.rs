//! The calibration audit (ARCHITECTURE §0 job 3): what a user runs to trust an
//! artifact. From the artifact and the site's data it
//! 1. re-derives the training season's error samples, recomputes f at the
//!    recorded calibration decision hours and checks the scores equal the
//!    stored ones;
//! 2. checks the order-statistic index k* and θ follow the rule of
//!    [`crate::calibrate`], that N_calib ≥ log β / log(1 − ε), that the
//!    calibration hours are 24 h apart and that no training window overlaps a
//!    calibration window (|t − t_c| < H);
//! 3. measures the coverage of each set and of D_amb × D_sol on a season
//!    (the fraction of its error samples with f(u) ≤ θ) with a Clopper–Pearson
//!    interval, and states the guarantee P_D{ P{w ∈ D} ≥ 1 − ε } ≥ 1 − β;
//! 4. for an artifact with a post-processing, works on the errors of the
//!    post-processed forecast (the caller passes that archive, made from the
//!    provider's with the artifact's own post-processing) and checks every
//!    calibration hour was held out of the post-processing fit.
//!
//! The interval treats the season's samples as independent; neighbouring
//! hourly windows overlap, so it is narrower than the truth (nominal).
//!
//! ## Reference
//! C. J. Clopper, E. S. Pearson, "The use of confidence or fiducial limits
//! illustrated in the case of the binomial", Biometrika 26 (1934) 404–413.

use ddrmpc_online::artifact::{Artifact, ClearSkySet, SolarRegimes, SvcSet};
use ddrmpc_online::solar::SolarRegime;
use ddrmpc_online::time::format_utc;
use serde::Serialize;

use crate::calibrate::{self, log_binomial_upper_tail, CALIB_SPACING_S};
use crate::samples::{error_samples, ErrorSamples, SamplesError};
use crate::site::{Season, Site};

/// Relative tolerance of the score recomputation (the fit and the audit run
/// the same f on the same numbers; this only allows for another platform's libm).
pub const SCORE_REL_TOL: f64 = 1e-9;
/// Confidence level of the coverage intervals.
pub const COVERAGE_CONFIDENCE: f64 = 0.95;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AuditSeason {
    Train,
    Eval,
    /// The hours of this span that the artifact neither trained nor
    /// calibrated on (the deploy gate's check on the most recent days).
    Unseen(Season),
}

#[derive(Debug, thiserror::Error)]
pub enum AuditError {
    #[error("error samples of the {season} season")]
    Samples {
        season: &'static str,
        #[source]
        source: SamplesError,
    },
}

/// One named check and what it found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    pub name: String,
    pub ok: bool,
    pub detail: String,
}

/// Empirical coverage with a Clopper–Pearson interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coverage {
    pub samples: usize,
    pub inside: usize,
    pub fraction: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub confidence: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SetAudit {
    pub name: &'static str,
    pub n_train: usize,
    pub n_sv: usize,
    pub n_bsv: usize,
    pub n_calib: usize,
    pub epsilon: f64,
    pub beta: f64,
    pub theta: f64,
    pub order_statistic_k: usize,
    /// log β / log(1 − ε).
    pub n_calib_needed: f64,
    pub max_score_rel_diff: f64,
    pub coverage: Coverage,
    pub guarantee: String,
    pub checks: Vec<Check>,
    /// Lead-aware sets of the first k leads, k = 1..H (empty when not fitted).
    pub prefixes: Vec<PrefixAudit>,
}

/// Audit of the set of the first `leads` leads (`SvcSet::prefixes`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PrefixAudit {
    pub leads: usize,
    pub theta: f64,
    pub order_statistic_k: usize,
    pub max_score_rel_diff: f64,
    pub coverage: Coverage,
}

/// Audit of one regime of `Sets::solar_regimes`. Coverage is measured on
/// the season's decision hours of that regime only: the regime's guarantee
/// is conditional on the regime.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegimeAudit {
    pub regime: &'static str,
    /// Training-season hours of the regime, as recorded and as recomputed.
    pub season_hours: usize,
    pub season_hours_recomputed: usize,
    /// Hours of the measured season in this regime.
    pub measured_hours: usize,
    /// The regime's own set; `None` when it falls back to the pooled set.
    pub set: Option<SetAudit>,
    /// Why it falls back (empty when it has a set).
    pub fallback_reason: String,
    /// Fallback regimes: coverage of the pooled clear-sky set's prefixes
    /// k = 1..H on this regime's hours, for information (the pooled set's
    /// guarantee is marginal, not per regime, so nothing is checked).
    pub pooled_prefix_coverage: Vec<Coverage>,
    pub checks: Vec<Check>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AuditReport {
    pub site: String,
    pub season: AuditSeason,
    pub season_utc: [String; 2],
    pub ambient: SetAudit,
    pub solar: SetAudit,
    /// The solar set in clear-sky units, when the artifact has one.
    pub solar_clear_sky: Option<SetAudit>,
    /// The context-conditioned solar sets, one entry per regime (empty when
    /// the artifact has none).
    pub solar_regimes: Vec<RegimeAudit>,
    pub joint: Coverage,
    pub joint_guarantee: String,
    pub checks: Vec<Check>,
    pub passed: bool,
}

impl std::fmt::Display for Coverage {
    /// `inside/samples = fraction (95 % CI low .. high)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}/{} = {:.4} ({:.0} % CI {:.4} .. {:.4})",
            self.inside,
            self.samples,
            self.fraction,
            100.0 * self.confidence,
            self.ci_low,
            self.ci_high
        )
    }
}

/// Smallest and largest p with the binomial tails at (1 − confidence)/2.
pub fn clopper_pearson(inside: usize, n: usize, confidence: f64) -> (f64, f64) {
    let a = 0.5 * (1.0 - confidence);
    let log_a = a.ln();
    let bisect = |f: &dyn Fn(f64) -> bool| {
        // f is false at 0 and true at 1, monotone in p.
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if f(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + hi)
    };
    // Lower: P(X ≥ inside; p) = a; upper: P(X ≤ inside; p) = a ⇔ P(X ≥ inside+1; p) = 1 − a.
    let low = if inside == 0 {
        0.0
    } else {
        bisect(&|p| log_binomial_upper_tail(n, p, inside) >= log_a)
    };
    let high = if inside == n {
        1.0
    } else {
        bisect(&|p| log_binomial_upper_tail(n, p, inside + 1) >= (1.0 - a).ln())
    };
    (low, high)
}

pub(crate) fn coverage(flags: &[bool]) -> Coverage {
    let n = flags.len();
    let inside = flags.iter().filter(|&&b| b).count();
    let (ci_low, ci_high) = if n == 0 {
        (0.0, 1.0)
    } else {
        clopper_pearson(inside, n, COVERAGE_CONFIDENCE)
    };
    Coverage {
        samples: n,
        inside,
        fraction: if n == 0 { f64::NAN } else { inside as f64 / n as f64 },
        ci_low,
        ci_high,
        confidence: COVERAGE_CONFIDENCE,
    }
}

/// The data contradict "P{w ∈ D} ≥ 1 − ε" when even the upper end of the
/// coverage interval lies below 1 − ε.
pub(crate) fn coverage_check(what: &str, c: &Coverage, epsilon: f64) -> Check {
    let target = 1.0 - epsilon;
    let contradicted = c.samples > 0 && c.ci_high < target;
    check(
        &format!("coverage of {what} does not contradict P >= 1 - epsilon"),
        !contradicted,
        format!(
            "{}/{} inside, {:.0} % interval {:.4} .. {:.4} against {target:.4}{}",
            c.inside,
            c.samples,
            100.0 * c.confidence,
            c.ci_low,
            c.ci_high,
            if contradicted {
                ": the data contradict the guarantee"
            } else {
                ""
            }
        ),
    )
}

pub(crate) fn check(name: &str, ok: bool, detail: String) -> Check {
    Check {
        name: name.to_string(),
        ok,
        detail,
    }
}

fn audit_set(
    name: &'static str,
    set: &SvcSet,
    horizon: usize,
    train: &ErrorSamples,
    w_train: &[Vec<f64>],
    w_season: &[Vec<f64>],
) -> (SetAudit, Vec<bool>) {
    let mut checks = Vec::new();
    let mut missing = Vec::new();
    let mut recomputed = Vec::new();
    for &t in &set.calib_hours_utc {
        match train.decision_hours_utc.binary_search(&t) {
            Ok(i) => recomputed.push(set.score(&w_train[i])),
            Err(_) => missing.push(format_utc(t)),
        }
    }
    checks.push(check(
        "calibration hours found in the re-derived training season",
        missing.is_empty(),
        if missing.is_empty() {
            format!("all {} hours have an error sample", set.calib_hours_utc.len())
        } else {
            format!("{} missing, first {}", missing.len(), missing[0])
        },
    ));
    recomputed.sort_by(f64::total_cmp);
    let mut max_rel = 0.0_f64;
    let same_len = recomputed.len() == set.calibration_scores.len();
    for (a, b) in recomputed.iter().zip(&set.calibration_scores) {
        max_rel = max_rel.max((a - b).abs() / b.abs().max(1.0));
    }
    if !same_len {
        max_rel = f64::INFINITY;
    }
    checks.push(check(
        "recomputed calibration scores equal the stored ones",
        max_rel <= SCORE_REL_TOL,
        format!(
            "{} recomputed, {} stored, max relative difference {max_rel:.3e} (tolerance {SCORE_REL_TOL:e})",
            recomputed.len(),
            set.calibration_scores.len()
        ),
    ));
    let needed = set.beta.ln() / (1.0 - set.epsilon).ln();
    checks.push(check(
        "N_calib >= log(beta)/log(1-epsilon)",
        set.n_calib as f64 >= needed && set.n_calib == set.calibration_scores.len(),
        format!("N_calib = {}, needed {needed:.3}", set.n_calib),
    ));
    match calibrate::order_statistic_k(set.n_calib, set.epsilon, set.beta) {
        Ok(k) => checks.push(check(
            "order-statistic index follows the rule",
            k == set.order_statistic_k,
            format!("rule gives k* = {k}, stored {}", set.order_statistic_k),
        )),
        Err(e) => checks.push(check("order-statistic index follows the rule", false, e.to_string())),
    }
    let k = set.order_statistic_k;
    let theta_ok = k >= 1
        && k <= recomputed.len()
        && (recomputed[k - 1] - set.theta).abs() <= SCORE_REL_TOL * set.theta.abs().max(1.0);
    checks.push(check(
        "theta is the k*-th smallest recomputed score",
        theta_ok,
        match recomputed.get(k.wrapping_sub(1)) {
            Some(v) => format!("theta = {}, recomputed k*-th score = {v}", set.theta),
            None => format!("theta = {}, no {k}-th recomputed score", set.theta),
        },
    ));
    let mut hours = set.calib_hours_utc.clone();
    hours.sort_unstable();
    let closest = hours.windows(2).map(|w| w[1] - w[0]).min();
    checks.push(check(
        "calibration hours at least 24 h apart",
        closest.is_none_or(|d| d >= CALIB_SPACING_S),
        match closest {
            Some(d) => format!("closest pair {:.1} h apart", d as f64 / 3600.0),
            None => "fewer than two calibration hours".into(),
        },
    ));
    let h_s = horizon as i64 * 3600;
    let overlaps = set
        .train_hours_utc
        .iter()
        .filter(|&&t| {
            let p = hours.partition_point(|&c| c < t);
            (p < hours.len() && (hours[p] - t).abs() < h_s) || (p > 0 && (hours[p - 1] - t).abs() < h_s)
        })
        .count();
    checks.push(check(
        "no training window overlaps a calibration window",
        overlaps == 0,
        format!(
            "{overlaps} of {} training hours within H = {horizon} h of a calibration hour",
            set.n_train
        ),
    ));
    let inside: Vec<bool> = w_season.iter().map(|u| set.score(u) <= set.theta).collect();
    let cov = coverage(&inside);
    checks.push(coverage_check("the set", &cov, set.epsilon));
    let mut prefixes = Vec::with_capacity(set.prefixes.len());
    for leads in 1..=set.prefixes.len() {
        let view = set.prefix_set(leads);
        let mut scores: Vec<f64> = set
            .calib_hours_utc
            .iter()
            .filter_map(|t| train.decision_hours_utc.binary_search(t).ok())
            .map(|i| view.score(&w_train[i][..leads]))
            .collect();
        scores.sort_by(f64::total_cmp);
        let max_rel = if scores.len() == view.calibration_scores.len() {
            scores
                .iter()
                .zip(&view.calibration_scores)
                .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
                .fold(0.0, f64::max)
        } else {
            f64::INFINITY
        };
        let k = view.order_statistic_k;
        let rule = calibrate::order_statistic_k(set.n_calib, set.epsilon, set.beta).ok();
        let theta_ok = rule == Some(k)
            && k >= 1
            && k <= scores.len()
            && (scores[k - 1] - view.theta).abs() <= SCORE_REL_TOL * view.theta.abs().max(1.0);
        checks.push(check(
            &format!("lead-aware set of the first {leads} leads: scores, k* and theta recomputed"),
            max_rel <= SCORE_REL_TOL && theta_ok,
            format!(
                "max relative score difference {max_rel:.3e}, k* = {k} (rule {}), theta = {}",
                rule.map_or("none".to_string(), |r| r.to_string()),
                view.theta
            ),
        ));
        let flags: Vec<bool> = w_season.iter().map(|u| view.score(&u[..leads]) <= view.theta).collect();
        let c = coverage(&flags);
        checks.push(coverage_check(
            &format!("the lead-aware set of the first {leads} leads"),
            &c,
            set.epsilon,
        ));
        prefixes.push(PrefixAudit {
            leads,
            theta: view.theta,
            order_statistic_k: k,
            max_score_rel_diff: max_rel,
            coverage: c,
        });
    }
    let audit = SetAudit {
        name,
        n_train: set.n_train,
        n_sv: set.support_vectors.len(),
        n_bsv: set.n_bsv,
        n_calib: set.n_calib,
        epsilon: set.epsilon,
        beta: set.beta,
        theta: set.theta,
        order_statistic_k: set.order_statistic_k,
        n_calib_needed: needed,
        max_score_rel_diff: max_rel,
        coverage: cov,
        guarantee: calibrate::guarantee_statement(name, set.n_calib, set.order_statistic_k, set.epsilon, set.beta),
        checks,
        prefixes,
    };
    (audit, inside)
}

/// Audit `artifact` against `site`'s data (observation and forecast files).
pub fn audit(
    artifact: &Artifact,
    site: &Site,
    observations: &std::path::Path,
    forecasts: &std::path::Path,
    season: AuditSeason,
) -> Result<AuditReport, AuditError> {
    let h = artifact.horizon;
    let train =
        crate::history::training_samples(observations, forecasts, site, h).map_err(|source| AuditError::Samples {
            season: "train",
            source,
        })?;
    let (season_range, measured) = match season {
        AuditSeason::Train => (site.train, None),
        AuditSeason::Eval => (
            site.eval,
            Some(
                error_samples(observations, forecasts, site, &site.eval, h)
                    .map_err(|source| AuditError::Samples { season: "eval", source })?,
            ),
        ),
        AuditSeason::Unseen(range) => {
            // Only the hours the artifact neither trained nor calibrated on.
            let sets = &artifact.sets;
            let seen: std::collections::HashSet<i64> = [&sets.ambient, &sets.solar]
                .iter()
                .flat_map(|s| s.train_hours_utc.iter().chain(&s.calib_hours_utc))
                .copied()
                .collect();
            let all =
                error_samples(observations, forecasts, site, &range, h).map_err(|source| AuditError::Samples {
                    season: "recent",
                    source,
                })?;
            (range, Some(crate::history::retain(all, |t| !seen.contains(&t))))
        }
    };
    let measured = measured.as_ref().unwrap_or(&train);
    let (ambient, amb_in) = audit_set(
        "ambient",
        &artifact.sets.ambient,
        h,
        &train,
        &train.ambient,
        &measured.ambient,
    );
    let (solar, sol_in) = audit_set("solar", &artifact.sets.solar, h, &train, &train.solar, &measured.solar);
    let solar_clear_sky = artifact.sets.solar_clear_sky.as_ref().map(|cs| {
        let units = |samples: &ErrorSamples| {
            crate::fit::clear_sky_units(
                &samples.solar,
                &samples.decision_hours_utc,
                artifact.site.latitude_deg,
                artifact.site.longitude_deg,
                cs.floor_w_m2,
            )
        };
        let (r_train, r_season) = (units(&train), units(measured));
        audit_set("solar (clear-sky units)", &cs.set, h, &train, &r_train, &r_season).0
    });
    let solar_regimes = match (&artifact.sets.solar_regimes, &artifact.sets.solar_clear_sky) {
        (Some(reg), Some(pooled)) => audit_regimes(artifact, reg, pooled, &train, measured),
        _ => Vec::new(),
    };
    let joint_flags: Vec<bool> = amb_in.iter().zip(&sol_in).map(|(a, b)| *a && *b).collect();
    let mut checks = vec![check(
        "artifact site matches the site file",
        artifact.site.name == site.name && artifact.schedule.utc_offset_h == site.utc_offset_h,
        format!("artifact {:?}, site file {:?}", artifact.site.name, site.name),
    )];
    let same_calib = artifact.sets.ambient.calib_hours_utc == artifact.sets.solar.calib_hours_utc;
    checks.push(check(
        "both sets calibrated on the same decision hours",
        same_calib,
        format!(
            "{} and {} hours",
            artifact.sets.ambient.n_calib, artifact.sets.solar.n_calib
        ),
    ));
    if let Some(cs) = &artifact.sets.solar_clear_sky {
        checks.push(check(
            "the clear-sky-unit solar set calibrated on the same decision hours",
            cs.set.calib_hours_utc == artifact.sets.solar.calib_hours_utc,
            format!("{} and {} hours", cs.set.n_calib, artifact.sets.solar.n_calib),
        ));
    }
    if let Some(pp) = &artifact.post_processing {
        // The calibration argument for post-processed errors needs the
        // post-processing to be independent of the calibration samples.
        let calib = &artifact.sets.ambient.calib_hours_utc;
        let missing = calib
            .iter()
            .filter(|t| pp.held_out_hours_utc.binary_search(t).is_err())
            .count();
        checks.push(check(
            "the calibration hours were held out of the post-processing fit",
            missing == 0,
            format!(
                "{} of {} calibration hours among its {} held-out hours",
                calib.len() - missing,
                calib.len(),
                pp.held_out_hours_utc.len()
            ),
        ));
    }
    checks.extend(crate::residual::audit_checks(artifact));
    let passed = checks
        .iter()
        .chain(&ambient.checks)
        .chain(&solar.checks)
        .chain(solar_clear_sky.iter().flat_map(|s| &s.checks))
        .chain(
            solar_regimes
                .iter()
                .flat_map(|g| g.checks.iter().chain(g.set.iter().flat_map(|s| &s.checks))),
        )
        .all(|c| c.ok);
    let (a, s) = (&artifact.sets.ambient, &artifact.sets.solar);
    Ok(AuditReport {
        site: site.name.clone(),
        season,
        season_utc: [format_utc(season_range.start_utc), format_utc(season_range.end_utc)],
        joint: coverage(&joint_flags),
        joint_guarantee: calibrate::joint_guarantee_statement(a.epsilon, s.epsilon, a.beta, s.beta),
        ambient,
        solar,
        solar_clear_sky,
        solar_regimes,
        checks,
        passed,
    })
}

/// Each regime of `reg`: its set audited on its own hours (calibration
/// recomputed, every training and calibration hour checked to lie in the
/// regime, coverage per prefix on the measured season's hours of the
/// regime), or for a fallback regime the pooled set's coverage there.
fn audit_regimes(
    artifact: &Artifact,
    reg: &SolarRegimes,
    pooled: &ClearSkySet,
    train: &ErrorSamples,
    measured: &ErrorSamples,
) -> Vec<RegimeAudit> {
    let (lat, lon) = (artifact.site.latitude_deg, artifact.site.longitude_deg);
    let h = artifact.horizon;
    let train_of = crate::fit::regimes_of(train, lat, lon, reg);
    let measured_of = crate::fit::regimes_of(measured, lat, lon, reg);
    let units = |samples: &ErrorSamples, floor: f64| {
        crate::fit::clear_sky_units(&samples.solar, &samples.decision_hours_utc, lat, lon, floor)
    };
    let mut out = Vec::new();
    for (g, entry) in SolarRegime::ALL.into_iter().zip(&reg.regimes) {
        let recomputed = train_of.iter().filter(|&&x| x == g).count();
        let mut checks = vec![check(
            &format!(
                "regime {}: recorded training-season hours equal the recomputed count",
                g.name()
            ),
            recomputed == entry.season_hours && entry.name == g.name(),
            format!(
                "{:?}: recorded {}, recomputed {recomputed}",
                entry.name, entry.season_hours
            ),
        )];
        let in_regime = |flags: &[SolarRegime], r: Vec<Vec<f64>>| -> Vec<Vec<f64>> {
            r.into_iter()
                .zip(flags)
                .filter(|(_, &x)| x == g)
                .map(|(u, _)| u)
                .collect()
        };
        let measured_hours = measured_of.iter().filter(|&&x| x == g).count();
        match &entry.set {
            Some(cs) => {
                let r_train = units(train, cs.floor_w_m2);
                let r_season = in_regime(&measured_of, units(measured, cs.floor_w_m2));
                let outside = cs
                    .set
                    .calib_hours_utc
                    .iter()
                    .chain(&cs.set.train_hours_utc)
                    .filter(|t| {
                        train
                            .decision_hours_utc
                            .binary_search(t)
                            .map_or(true, |i| train_of[i] != g)
                    })
                    .count();
                checks.push(check(
                    &format!(
                        "regime {}: every training and calibration hour lies in the regime",
                        g.name()
                    ),
                    outside == 0,
                    format!(
                        "{outside} of {} hours outside the regime or without a sample",
                        cs.set.calib_hours_utc.len() + cs.set.train_hours_utc.len()
                    ),
                ));
                let (set_audit, _) = audit_set(crate::fit::regime_set_name(g), &cs.set, h, train, &r_train, &r_season);
                out.push(RegimeAudit {
                    regime: g.name(),
                    season_hours: entry.season_hours,
                    season_hours_recomputed: recomputed,
                    measured_hours,
                    set: Some(set_audit),
                    fallback_reason: String::new(),
                    pooled_prefix_coverage: Vec::new(),
                    checks,
                });
            }
            None => {
                let r_season = in_regime(&measured_of, units(measured, pooled.floor_w_m2));
                let pooled_prefix_coverage = (1..=pooled.set.prefixes.len())
                    .map(|k| {
                        let view = pooled.set.prefix_set(k);
                        coverage(
                            &r_season
                                .iter()
                                .map(|u| view.score(&u[..k]) <= view.theta)
                                .collect::<Vec<_>>(),
                        )
                    })
                    .collect();
                checks.push(check(
                    &format!(
                        "regime {}: falls back to the pooled clear-sky set, with a reason",
                        g.name()
                    ),
                    !entry.fallback_reason.is_empty(),
                    entry.fallback_reason.clone(),
                ));
                out.push(RegimeAudit {
                    regime: g.name(),
                    season_hours: entry.season_hours,
                    season_hours_recomputed: recomputed,
                    measured_hours,
                    set: None,
                    fallback_reason: entry.fallback_reason.clone(),
                    pooled_prefix_coverage,
                    checks,
                });
            }
        }
    }
    out
}

/// One set's audit as text.
fn write_set(f: &mut std::fmt::Formatter<'_>, s: &SetAudit) -> std::fmt::Result {
    let mark = |ok: bool| if ok { "ok  " } else { "FAIL" };
    writeln!(
        f,
        "\n{}: N_train {}, SV {}, BSV {}, N_calib {}, k* {}, theta {:.6}",
        s.name, s.n_train, s.n_sv, s.n_bsv, s.n_calib, s.order_statistic_k, s.theta
    )?;
    for c in &s.checks {
        writeln!(f, "  [{}] {}: {}", mark(c.ok), c.name, c.detail)?;
    }
    let c = &s.coverage;
    writeln!(
        f,
        "  coverage {}/{} = {:.4} ({:.0} % CI {:.4} .. {:.4}; target >= {:.4})",
        c.inside,
        c.samples,
        c.fraction,
        100.0 * c.confidence,
        c.ci_low,
        c.ci_high,
        1.0 - s.epsilon
    )?;
    writeln!(f, "  guarantee: {}", s.guarantee)?;
    for p in &s.prefixes {
        let c = &p.coverage;
        writeln!(
            f,
            "  lead-aware, first {} lead(s): theta {:.6}, coverage {c}",
            p.leads, p.theta
        )?;
    }
    Ok(())
}

impl AuditReport {
    /// Every check of the report, its own and each set's.
    pub fn all_checks(&self) -> Vec<&Check> {
        self.checks
            .iter()
            .chain(&self.ambient.checks)
            .chain(&self.solar.checks)
            .chain(self.solar_clear_sky.iter().flat_map(|s| &s.checks))
            .chain(
                self.solar_regimes
                    .iter()
                    .flat_map(|g| g.checks.iter().chain(g.set.iter().flat_map(|s| &s.checks))),
            )
            .collect()
    }

    /// The failed checks as `name: detail`, in report order.
    pub fn failed_checks(&self) -> Vec<String> {
        self.all_checks()
            .into_iter()
            .filter(|c| !c.ok)
            .map(|c| format!("{}: {}", c.name, c.detail))
            .collect()
    }

    /// One line: the measured coverage of each set.
    pub fn coverage_line(&self) -> String {
        let mut parts = vec![
            format!(
                "ambient {}/{}",
                self.ambient.coverage.inside, self.ambient.coverage.samples
            ),
            format!("solar {}/{}", self.solar.coverage.inside, self.solar.coverage.samples),
        ];
        if let Some(cs) = &self.solar_clear_sky {
            parts.push(format!("clear-sky {}/{}", cs.coverage.inside, cs.coverage.samples));
        }
        format!(
            "coverage on {} .. {}: {} inside",
            self.season_utc[0],
            self.season_utc[1],
            parts.join(", ")
        )
    }
}

impl std::fmt::Display for AuditReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "audit of site {} on the {} season {} .. {}",
            self.site,
            match self.season {
                AuditSeason::Train => "Train",
                AuditSeason::Eval => "Eval",
                AuditSeason::Unseen(_) => "unseen recent",
            },
            self.season_utc[0],
            self.season_utc[1]
        )?;
        let mark = |ok: bool| if ok { "ok  " } else { "FAIL" };
        for c in &self.checks {
            writeln!(f, "  [{}] {}: {}", mark(c.ok), c.name, c.detail)?;
        }
        for s in [&self.ambient, &self.solar].into_iter().chain(&self.solar_clear_sky) {
            write_set(f, s)?;
        }
        for g in &self.solar_regimes {
            writeln!(
                f,
                "\nsolar regime {}: {} training-season hours (recomputed {}), {} hours in the measured season",
                g.regime, g.season_hours, g.season_hours_recomputed, g.measured_hours
            )?;
            for c in &g.checks {
                writeln!(f, "  [{}] {}: {}", mark(c.ok), c.name, c.detail)?;
            }
            match &g.set {
                Some(s) => write_set(f, s)?,
                None => {
                    writeln!(
                        f,
                        "  no set of its own: the pooled clear-sky set decides (its guarantee is marginal, not per regime)"
                    )?;
                    for (k, c) in g.pooled_prefix_coverage.iter().enumerate() {
                        writeln!(
                            f,
                            "  pooled set on this regime, first {} lead(s): coverage {c}, not checked",
                            k + 1
                        )?;
                    }
                }
            }
        }
        let c = &self.joint;
        writeln!(f, "\njoint D_ambient x D_solar: coverage {c}")?;
        writeln!(f, "  {}", self.joint_guarantee)?;
        writeln!(
            f,
            "  (intervals treat the hourly samples as independent; overlapping windows make them nominal)"
        )?;
        writeln!(f, "\naudit {}", if self.passed { "passed" } else { "FAILED" })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_contradicts_only_when_the_whole_interval_is_below_target() {
        // 90/100 inside: the 95 % interval is about 0.824 .. 0.951.
        let c = coverage(&(0..100).map(|i| i < 90).collect::<Vec<_>>());
        assert!(c.ci_high > 0.95 && c.ci_high < 0.96, "{c:?}");
        assert!(coverage_check("x", &c, 0.05).ok);
        assert!(!coverage_check("x", &c, 0.04).ok);
        let all: Vec<bool> = vec![true; 45];
        assert!(coverage_check("x", &coverage(&all), 0.05).ok);
        assert!(coverage_check("x", &coverage(&[]), 0.05).ok);
    }

    #[test]
    fn clopper_pearson_matches_closed_forms() {
        // x = 0: upper = 1 − (a)^{1/n}; x = n: lower = a^{1/n}, a = 0.025.
        let n = 45;
        let (lo, hi) = clopper_pearson(0, n, 0.95);
        assert_eq!(lo, 0.0);
        assert!((hi - (1.0 - 0.025f64.powf(1.0 / n as f64))).abs() < 1e-12);
        let (lo, hi) = clopper_pearson(n, n, 0.95);
        assert_eq!(hi, 1.0);
        assert!((lo - 0.025f64.powf(1.0 / n as f64)).abs() < 1e-12);
        // A textbook value: x = 5 of n = 20, 95 %: (0.0866, 0.4910).
        let (lo, hi) = clopper_pearson(5, 20, 0.95);
        assert!((lo - 0.08657).abs() < 1e-4 && (hi - 0.49105).abs() < 1e-4, "{lo} {hi}");
    }
}
