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
//!    a check on fewer samples than [`min_testable_samples`] fails as "not
//!    tested" (it could not fail whatever the set), and the deploy gate's
//!    unseen window must hold at least that many decision hours;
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

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::time::format_utc;
use serde::Serialize;

use crate::calibrate;
use crate::formats::{ForecastArchive, ObservationRow};
use crate::samples::{error_samples, ErrorSamples, SamplesError};
use crate::site::{Season, Site};

mod coverage;
mod model_residual;
mod regimes;
mod report;
mod sets;

pub(crate) use coverage::{check, coverage, coverage_check};
pub use coverage::{clopper_pearson, min_testable_samples};
use regimes::audit_regimes;
use sets::audit_set;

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

/// The season an audit measures coverage on and its samples (`None`: the
/// training season, whose samples the audit already has).
fn season_samples(
    artifact: &Artifact,
    site: &Site,
    observations: &[ObservationRow],
    forecasts: &ForecastArchive,
    season: AuditSeason,
) -> Result<(Season, Option<ErrorSamples>), AuditError> {
    let h = artifact.horizon;
    Ok(match season {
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
            // A window without a decision hour (`retrain --gate-days 0`) has
            // no sample: the gate's window check below refuses it.
            let all = match error_samples(observations, forecasts, site, &range, h) {
                Ok(all) => all,
                Err(SamplesError::EmptySeason { .. }) => ErrorSamples::empty(h),
                Err(source) => {
                    return Err(AuditError::Samples {
                        season: "recent",
                        source,
                    })
                }
            };
            (range, Some(all.retain_hours(|t| !seen.contains(&t))))
        }
    })
}

/// The checks on the artifact as a whole: its site, the seen window of a
/// gate, the sets' shared calibration hours, the post-processing's held-out hours.
fn artifact_checks(artifact: &Artifact, site: &Site, season: AuditSeason, measured: &ErrorSamples) -> Vec<Check> {
    let mut checks = vec![check(
        "artifact site matches the site file",
        artifact.site.name == site.name && artifact.schedule.utc_offset_h == site.utc_offset_h,
        format!("artifact {:?}, site file {:?}", artifact.site.name, site.name),
    )];
    if let AuditSeason::Unseen(range) = season {
        checks.push(unseen_window_check(artifact, &range, measured.decision_hours_utc.len()));
    }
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
    checks
}

/// Audit `artifact` against `site`'s data (its observations and the archive
/// its sets are about).
pub fn audit(
    artifact: &Artifact,
    site: &Site,
    observations: &[ObservationRow],
    forecasts: &ForecastArchive,
    season: AuditSeason,
) -> Result<AuditReport, AuditError> {
    let h = artifact.horizon;
    let train =
        crate::history::training_samples(observations, forecasts, site, h).map_err(|source| AuditError::Samples {
            season: "train",
            source,
        })?;
    let (season_range, measured) = season_samples(artifact, site, observations, forecasts, season)?;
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
    let mut checks = artifact_checks(artifact, site, season, measured);
    checks.extend(model_residual::model_residual_checks(artifact));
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

/// The deploy gate's evidence: the unseen window must hold at least
/// [`min_testable_samples`] decision hours for the set with the largest ε
/// (so that the coverage check of every set and prefix can fail), else the
/// candidate is refused with the numbers.
fn unseen_window_check(artifact: &Artifact, range: &Season, hours: usize) -> Check {
    let sets = &artifact.sets;
    let epsilon = [&sets.ambient, &sets.solar]
        .into_iter()
        .chain(sets.solar_clear_sky.iter().map(|cs| &cs.set))
        .chain(
            sets.solar_regimes
                .iter()
                .flat_map(|r| r.regimes.iter().filter_map(|g| g.set.as_ref().map(|cs| &cs.set))),
        )
        .map(|s| s.epsilon)
        .fold(0.0, f64::max);
    let needed = min_testable_samples(epsilon);
    check(
        "the unseen window has enough decision hours to test every set and prefix",
        hours >= needed,
        format!(
            "{hours} decision hours in {} .. {} that the artifact neither trained nor calibrated on; \
             at least {needed} needed for epsilon = {epsilon}",
            format_utc(range.start_utc),
            format_utc(range.end_utc)
        ),
    )
}
