//! The sets' checks: each SVC set with its prefixes, the clear-sky-unit
//! sets and the regimes, every refusal naming the set's field.

use crate::artifact::{ClearSkySet, SolarRegimes, SvcSet};
use crate::encoding::ArtifactError;

/// The context-conditioned solar sets (`sets.solar_regimes`); `pooled`: the
/// artifact has the clear-sky set they fall back on.
pub(super) fn check_regimes(r: &SolarRegimes, pooled: bool, h: usize) -> Result<(), ArtifactError> {
    let bad = |msg: String| Err(ArtifactError::Inconsistent(msg));
    let name = "sets.solar_regimes";
    if !pooled {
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
    Ok(())
}

pub(super) fn check_set(name: &str, s: &SvcSet, h: usize) -> Result<(), ArtifactError> {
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
    check_prefixes(name, s)
}

/// Each prefix set of `s`: its whitening matrix, calibration scores and θ.
fn check_prefixes(name: &str, s: &SvcSet) -> Result<(), ArtifactError> {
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

/// A clear-sky-unit solar set ([`ClearSkySet`]) named `name`.
pub(super) fn check_clear_sky(name: &str, cs: &ClearSkySet, h: usize) -> Result<(), ArtifactError> {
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
