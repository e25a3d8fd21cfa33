//! One set's audit: the calibration scores recomputed at the recorded hours,
//! the rule's k* and θ, the spacing of the calibration hours, the training
//! windows clear of them, and the coverage of the set and of its prefixes.

use ddrmpc_online::artifact::SvcSet;
use ddrmpc_online::time::format_utc;

use super::{check, coverage, coverage_check, PrefixAudit, SetAudit, SCORE_REL_TOL};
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
