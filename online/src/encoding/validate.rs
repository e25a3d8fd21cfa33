//! The semantic checks of a decoded artifact: after the non-finite check,
//! the dimensions and ranges that tie the model, horizon, sets, σ, the
//! estimator and the post-processing together.

use super::error::ArtifactError;
use super::finite::check_finite;
use crate::artifact::{Artifact, ClearSkySet, SvcSet, FORMAT_VERSION};

/// Everything a controller relies on: finite numbers everywhere (checked
/// first, so the error names the field), then dimensions and ranges that tie
/// the model, horizon, sets, σ and estimator together.
pub fn validate(a: &Artifact) -> Result<(), ArtifactError> {
    check_finite(a)?;
    let bad = |msg: String| Err(ArtifactError::Inconsistent(msg));
    if a.format_version != FORMAT_VERSION {
        return bad(format!(
            "payload format_version = {} but the header says {FORMAT_VERSION}",
            a.format_version
        ));
    }
    let h = a.horizon;
    if h == 0 || h > 24 * 14 {
        return bad(format!("horizon = {h} is outside [1, 336]"));
    }
    if a.dt_s <= 0.0 {
        return bad(format!("dt_s = {} is not positive", a.dt_s));
    }
    if a.dt_s != a.model.dt_s {
        return bad(format!("dt_s = {} differs from model.dt_s = {}", a.dt_s, a.model.dt_s));
    }
    if a.u_max_w <= 0.0 {
        return bad(format!("u_max_w = {} is not positive", a.u_max_w));
    }
    a.model.check().map_err(ArtifactError::Inconsistent)?;
    a.schedule.check().map_err(ArtifactError::Inconsistent)?;
    if !(-90.0..=90.0).contains(&a.site.latitude_deg) {
        return bad(format!(
            "site.latitude_deg = {} is outside [-90, 90]",
            a.site.latitude_deg
        ));
    }
    if !(-180.0..=180.0).contains(&a.site.longitude_deg) {
        return bad(format!(
            "site.longitude_deg = {} is outside [-180, 180]",
            a.site.longitude_deg
        ));
    }
    if a.cost.penalty_kwh_per_k <= 0.0 {
        return bad(format!(
            "cost.penalty_kwh_per_k = {} is not positive",
            a.cost.penalty_kwh_per_k
        ));
    }
    check_set("sets.ambient", &a.sets.ambient, h)?;
    check_set("sets.solar", &a.sets.solar, h)?;
    if let Some(cs) = &a.sets.solar_clear_sky {
        check_clear_sky("sets.solar_clear_sky", cs, h)?;
    }
    if let Some(r) = &a.sets.solar_regimes {
        let name = "sets.solar_regimes";
        if a.sets.solar_clear_sky.is_none() {
            return bad(format!(
                "{name} is present but sets.solar_clear_sky, the fallback of its regimes, is not"
            ));
        }
        if r.sun_min_w_m2 <= 0.0 {
            return bad(format!("{name}.sun_min_w_m2 = {} is not positive", r.sun_min_w_m2));
        }
        if !(r.clear_index_min > 0.0 && r.clear_index_min <= 1.0) {
            return bad(format!(
                "{name}.clear_index_min = {} is outside (0, 1]",
                r.clear_index_min
            ));
        }
        let expected = crate::solar::SolarRegime::ALL;
        if r.regimes.len() != expected.len() {
            return bad(format!(
                "{name}.regimes has {} entries, expected {}",
                r.regimes.len(),
                expected.len()
            ));
        }
        for (i, (g, want)) in r.regimes.iter().zip(expected).enumerate() {
            if g.name != want.name() {
                return bad(format!(
                    "{name}.regimes[{i}].name = {:?}, expected {:?}",
                    g.name,
                    want.name()
                ));
            }
            match &g.set {
                Some(cs) => check_clear_sky(&format!("{name}.regimes[{i}].set"), cs, h)?,
                None if g.fallback_reason.is_empty() => {
                    return bad(format!("{name}.regimes[{i}] has neither a set nor a fallback reason"))
                }
                None => {}
            }
        }
    }
    if a.rmpc_sigma.len() != 2 * h {
        return bad(format!(
            "rmpc_sigma has {} entries, expected 2·horizon = {}",
            a.rmpc_sigma.len(),
            2 * h
        ));
    }
    if let Some(i) = a.rmpc_sigma.iter().position(|&s| s <= 0.0) {
        return bad(format!("rmpc_sigma[{i}] = {} is not positive", a.rmpc_sigma[i]));
    }
    let n = a.model.n_states();
    let est = &a.estimator;
    if est.gain.len() != n {
        return bad(format!(
            "estimator.gain has {} entries, the model has {n} states",
            est.gain.len()
        ));
    }
    if est.process_noise_k2.len() != n {
        return bad(format!(
            "estimator.process_noise_k2 has {} entries, the model has {n} states",
            est.process_noise_k2.len()
        ));
    }
    if let Some(i) = est.process_noise_k2.iter().position(|&q| q < 0.0) {
        return bad(format!("estimator.process_noise_k2[{i}] is negative"));
    }
    if est.measurement_noise_k2 < 0.0 {
        return bad("estimator.measurement_noise_k2 is negative".into());
    }
    // Last, so that a horizon mismatch is reported on the sets first.
    if let Some(pp) = &a.post_processing {
        pp.check(h)
            .map_err(|(field, why)| ArtifactError::Inconsistent(format!("{field}: {why}")))?;
    }
    if let Some(r) = &a.model_residual {
        check_residual(r, h)?;
    }
    Ok(())
}

fn check_residual(r: &crate::artifact::ModelResidual, h: usize) -> Result<(), ArtifactError> {
    let bad = |msg: String| Err(ArtifactError::Inconsistent(format!("model_residual.{msg}")));
    for (field, v) in [("floor_raise_k", &r.floor_raise_k), ("scale_k", &r.scale_k)] {
        if v.len() != h {
            return bad(format!("{field} has {} entries, expected the horizon {h}", v.len()));
        }
    }
    if let Some(k) = r.floor_raise_k.iter().position(|&d| d < 0.0) {
        return bad(format!("floor_raise_k[{k}] is negative"));
    }
    if let Some(k) = r.scale_k.iter().position(|&s| s <= 0.0) {
        return bad(format!("scale_k[{k}] is not positive"));
    }
    if !(r.epsilon > 0.0 && r.epsilon < 1.0 && r.beta > 0.0 && r.beta < 1.0) {
        return bad(format!(
            "epsilon = {}, beta = {}: both must be in (0, 1)",
            r.epsilon, r.beta
        ));
    }
    let n = r.calibration_scores.len();
    if r.calib_hours_utc.len() != n {
        return bad(format!(
            "calib_hours_utc has {} entries, calibration_scores {n}",
            r.calib_hours_utc.len()
        ));
    }
    if r.order_statistic_k == 0 || r.order_statistic_k > n {
        return bad(format!(
            "order_statistic_k = {} is outside [1, {n}]",
            r.order_statistic_k
        ));
    }
    if let Some(from) = r.out_of_sample_from_utc {
        if let Some(t) = r.calib_hours_utc.iter().find(|&&t| t < from) {
            return bad(format!(
                "calib_hours_utc has {t}, before out_of_sample_from_utc = {from}"
            ));
        }
    }
    if r.calibration_scores.windows(2).any(|w| w[0] > w[1]) {
        return bad("calibration_scores are not ascending".into());
    }
    if r.theta != r.calibration_scores[r.order_statistic_k - 1] {
        return bad(format!(
            "theta = {} is not calibration_scores[{}] = {}",
            r.theta,
            r.order_statistic_k - 1,
            r.calibration_scores[r.order_statistic_k - 1]
        ));
    }
    Ok(())
}

fn check_set(name: &str, s: &SvcSet, h: usize) -> Result<(), ArtifactError> {
    let bad = |msg: String| Err(ArtifactError::Inconsistent(format!("{name}.{msg}")));
    crate::model::check_matrix(&format!("{name}.q"), &s.q, h, h).map_err(ArtifactError::Inconsistent)?;
    let n_sv = s.support_vectors.len();
    if n_sv == 0 {
        return bad("support_vectors is empty".into());
    }
    crate::model::check_matrix(&format!("{name}.support_vectors"), &s.support_vectors, n_sv, h)
        .map_err(ArtifactError::Inconsistent)?;
    if s.alpha.len() != n_sv {
        return bad(format!(
            "alpha has {} entries, there are {n_sv} support vectors",
            s.alpha.len()
        ));
    }
    if let Some(i) = s.alpha.iter().position(|&a| a <= 0.0) {
        return bad(format!("alpha[{i}] = {} is not positive", s.alpha[i]));
    }
    if s.l.len() != h {
        return bad(format!("l has {} entries, expected horizon = {h}", s.l.len()));
    }
    if !(s.nu > 0.0 && s.nu <= 1.0) {
        return bad(format!("nu = {} is outside (0, 1]", s.nu));
    }
    if !(s.epsilon > 0.0 && s.epsilon < 1.0) {
        return bad(format!("epsilon = {} is outside (0, 1)", s.epsilon));
    }
    if !(s.beta > 0.0 && s.beta < 1.0) {
        return bad(format!("beta = {} is outside (0, 1)", s.beta));
    }
    if s.n_bsv > n_sv {
        return bad(format!("n_bsv = {} exceeds the {n_sv} support vectors", s.n_bsv));
    }
    if n_sv > s.n_train {
        return bad(format!("{n_sv} support vectors but n_train = {}", s.n_train));
    }
    if s.train_hours_utc.len() != s.n_train {
        return bad(format!(
            "train_hours_utc has {} entries, n_train = {}",
            s.train_hours_utc.len(),
            s.n_train
        ));
    }
    if s.calibration_scores.len() != s.n_calib || s.calib_hours_utc.len() != s.n_calib {
        return bad(format!(
            "n_calib = {} but calibration_scores has {} and calib_hours_utc {} entries",
            s.n_calib,
            s.calibration_scores.len(),
            s.calib_hours_utc.len()
        ));
    }
    if let Some(i) = s.calibration_scores.windows(2).position(|w| w[0] > w[1]) {
        return bad(format!("calibration_scores are not ascending at index {}", i + 1));
    }
    if s.order_statistic_k == 0 || s.order_statistic_k > s.n_calib {
        return bad(format!(
            "order_statistic_k = {} is outside [1, n_calib = {}]",
            s.order_statistic_k, s.n_calib
        ));
    }
    let kth = s.calibration_scores[s.order_statistic_k - 1];
    if (s.theta - kth).abs() > 1e-9 * kth.abs().max(1.0) {
        return bad(format!(
            "theta = {} is not calibration_scores[order_statistic_k − 1] = {kth}",
            s.theta
        ));
    }
    if !s.prefixes.is_empty() && s.prefixes.len() != h {
        return bad(format!(
            "prefixes has {} entries, expected 0 or horizon = {h}",
            s.prefixes.len()
        ));
    }
    for (i, p) in s.prefixes.iter().enumerate() {
        let k = i + 1;
        let field = format!("{name}.prefixes[{i}]");
        crate::model::check_matrix(&format!("{field}.q"), &p.q, k, k).map_err(ArtifactError::Inconsistent)?;
        if p.calibration_scores.len() != s.n_calib {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.calibration_scores has {} entries, n_calib = {}",
                p.calibration_scores.len(),
                s.n_calib
            )));
        }
        if p.calibration_scores.windows(2).any(|w| w[0] > w[1]) {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.calibration_scores are not ascending"
            )));
        }
        if p.order_statistic_k == 0 || p.order_statistic_k > s.n_calib {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.order_statistic_k = {} is outside [1, n_calib = {}]",
                p.order_statistic_k, s.n_calib
            )));
        }
        let kth = p.calibration_scores[p.order_statistic_k - 1];
        if (p.theta - kth).abs() > 1e-9 * kth.abs().max(1.0) {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.theta = {} is not calibration_scores[order_statistic_k − 1] = {kth}",
                p.theta
            )));
        }
    }
    Ok(())
}

/// A clear-sky-unit solar set ([`crate::artifact::ClearSkySet`]) named `name`.
fn check_clear_sky(name: &str, cs: &ClearSkySet, h: usize) -> Result<(), ArtifactError> {
    let bad = |msg: String| Err(ArtifactError::Inconsistent(msg));
    check_set(&format!("{name}.set"), &cs.set, h)?;
    if cs.floor_w_m2 <= 0.0 {
        return bad(format!("{name}.floor_w_m2 = {} is not positive", cs.floor_w_m2));
    }
    if cs.scale.len() != h {
        return bad(format!(
            "{name}.scale has {} entries, expected horizon = {h}",
            cs.scale.len()
        ));
    }
    if let Some(i) = cs.scale.iter().position(|&s| s <= 0.0) {
        return bad(format!("{name}.scale[{i}] = {} is not positive", cs.scale[i]));
    }
    if cs.set.prefixes.len() != h {
        return bad(format!(
            "{name}.set.prefixes has {} entries, expected horizon = {h}",
            cs.set.prefixes.len()
        ));
    }
    Ok(())
}
