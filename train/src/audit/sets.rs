//! One set's audit: the calibration scores recomputed at the recorded hours,
//! the rule's k* and θ, the spacing of the calibration hours, the training
//! windows clear of them, and the coverage of the set and of its prefixes.

use ddrmpc_online::artifact::SvcSet;
use ddrmpc_online::time::format_utc;

use super::{check, coverage, coverage_check, Check, PrefixAudit, SetAudit, SCORE_REL_TOL};
use crate::calibrate::{self, CALIB_SPACING_S};
use crate::samples::ErrorSamples;

pub(super) fn audit_set(
    name: &'static str,
    set: &SvcSet,
    horizon: usize,
    train: &ErrorSamples,
    w_train: &[Vec<f64>],
    w_season: &[Vec<f64>],
) -> (SetAudit, Vec<bool>) {
    let mut checks = Vec::new();
    let recomputed = recompute_scores(set, train, w_train, &mut checks);
    let max_rel = max_rel_diff(&recomputed, &set.calibration_scores);
    checks.push(check(
        "recomputed calibration scores equal the stored ones",
        max_rel <= SCORE_REL_TOL,
        format!(
            "{} recomputed, {} stored, max relative difference {max_rel:.3e} (tolerance {SCORE_REL_TOL:e})",
            recomputed.len(),
            set.calibration_scores.len()
        ),
    ));
    let needed = rule_checks(set, &recomputed, &mut checks);
    spacing_checks(set, horizon, &mut checks);
    let inside: Vec<bool> = w_season.iter().map(|u| set.score(u) <= set.theta).collect();
    let cov = coverage(&inside);
    checks.push(coverage_check("the set", &cov, set.epsilon));
    let prefixes = (1..=set.prefixes.len())
        .map(|leads| prefix_audit(set, leads, train, w_train, w_season, &mut checks))
        .collect();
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

/// The scores of the set's calibration hours recomputed from the training
/// season's samples, sorted; checks that every hour has a sample.
fn recompute_scores(set: &SvcSet, train: &ErrorSamples, w_train: &[Vec<f64>], checks: &mut Vec<Check>) -> Vec<f64> {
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
    recomputed
}

/// Largest relative difference of sorted recomputed scores from the stored
/// ones (infinite when their numbers differ).
fn max_rel_diff(recomputed: &[f64], stored: &[f64]) -> f64 {
    if recomputed.len() != stored.len() {
        return f64::INFINITY;
    }
    recomputed
        .iter()
        .zip(stored)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0, f64::max)
}

/// Whether `theta` is the `k`-th smallest of the sorted `scores`.
fn theta_is_kth(scores: &[f64], k: usize, theta: f64) -> bool {
    k >= 1 && k <= scores.len() && (scores[k - 1] - theta).abs() <= SCORE_REL_TOL * theta.abs().max(1.0)
}

/// Checks of the calibration rule: N_calib, k* and θ; returns the N_calib needed.
fn rule_checks(set: &SvcSet, recomputed: &[f64], checks: &mut Vec<Check>) -> f64 {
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
    checks.push(check(
        "theta is the k*-th smallest recomputed score",
        theta_is_kth(recomputed, k, set.theta),
        match recomputed.get(k.wrapping_sub(1)) {
            Some(v) => format!("theta = {}, recomputed k*-th score = {v}", set.theta),
            None => format!("theta = {}, no {k}-th recomputed score", set.theta),
        },
    ));
    needed
}

/// Checks that the calibration hours are 24 h apart and that no training
/// window of `horizon` hours overlaps a calibration window.
fn spacing_checks(set: &SvcSet, horizon: usize, checks: &mut Vec<Check>) {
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
}

/// The lead-aware set of the first `leads` leads: its scores, k* and θ
/// recomputed, and its coverage of the season.
fn prefix_audit(
    set: &SvcSet,
    leads: usize,
    train: &ErrorSamples,
    w_train: &[Vec<f64>],
    w_season: &[Vec<f64>],
    checks: &mut Vec<Check>,
) -> PrefixAudit {
    let view = set.prefix_set(leads);
    let mut scores: Vec<f64> = set
        .calib_hours_utc
        .iter()
        .filter_map(|t| train.decision_hours_utc.binary_search(t).ok())
        .map(|i| view.score(&w_train[i][..leads]))
        .collect();
    scores.sort_by(f64::total_cmp);
    let max_rel = max_rel_diff(&scores, &view.calibration_scores);
    let k = view.order_statistic_k;
    let rule = calibrate::order_statistic_k(set.n_calib, set.epsilon, set.beta).ok();
    let theta_ok = rule == Some(k) && theta_is_kth(&scores, k, view.theta);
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
    PrefixAudit {
        leads,
        theta: view.theta,
        order_statistic_k: k,
        max_score_rel_diff: max_rel,
        coverage: c,
    }
}
