//! The one place that decides whether an artifact can be used: every check a
//! controller, the server and the auditor rely on, for a decoded file and an
//! artifact built in memory alike. [`validate`] is the only way to a
//! [`ValidArtifact`] (decoding calls it), and `Controller::new` and the
//! server accept nothing else.
//!
//! In order: finite numbers everywhere (`finite.rs`, so the error names the
//! field), then the dimensions and ranges that tie the model, horizon, sets
//! (`sets.rs`), σ, the estimator, the post-processing, the model residual and
//! the state limit together.

mod finite;
mod sets;

use std::ops::Deref;

use super::error::ArtifactError;
use crate::artifact::{Artifact, StateLimit, FORMAT_VERSION};
use crate::model::DiscreteModel;
use crate::protocol::{PIPE_RANGE_C, PIPE_STATE, TEMP_RANGE_C};
use finite::check_finite;
use sets::{check_clear_sky, check_regimes, check_set};

/// An artifact that passed [`validate`]: the only kind a controller is built
/// from. Read it as an [`Artifact`] (`Deref`); to change it, take the
/// artifact out ([`ValidArtifact::into_inner`]) and validate it again.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidArtifact(Artifact);

impl ValidArtifact {
    pub fn artifact(&self) -> &Artifact {
        &self.0
    }

    pub fn into_inner(self) -> Artifact {
        self.0
    }

    /// The state limit as the LP takes it: the state's index and the bound.
    pub fn node_limit(&self) -> Option<(usize, f64)> {
        let l = self.0.node_limit.as_ref()?;
        let node = self.0.model.states.iter().position(|s| *s == l.state)?;
        Some((node, l.max_c))
    }
}

impl Deref for ValidArtifact {
    type Target = Artifact;

    fn deref(&self) -> &Artifact {
        &self.0
    }
}

impl PartialEq<Artifact> for ValidArtifact {
    fn eq(&self, other: &Artifact) -> bool {
        self.0 == *other
    }
}

impl AsRef<Artifact> for ValidArtifact {
    fn as_ref(&self) -> &Artifact {
        &self.0
    }
}

/// Everything a controller relies on, or the first refusal, naming the field.
pub fn validate(artifact: Artifact) -> Result<ValidArtifact, ArtifactError> {
    check(&artifact)?;
    Ok(ValidArtifact(artifact))
}

/// [`validate`] without taking the artifact (`save` checks what it writes).
pub(super) fn check(a: &Artifact) -> Result<(), ArtifactError> {
    check_finite(a)?;
    check_scalars(a)?;
    let h = a.horizon;
    check_set("sets.ambient", &a.sets.ambient, h)?;
    check_set("sets.solar", &a.sets.solar, h)?;
    if let Some(cs) = &a.sets.solar_clear_sky {
        check_clear_sky("sets.solar_clear_sky", cs, h)?;
    }
    if let Some(r) = &a.sets.solar_regimes {
        check_regimes(r, a.sets.solar_clear_sky.is_some(), h)?;
    }
    check_sigma_and_estimator(a)?;
    // After the sets, so that a horizon mismatch is reported on them first.
    if let Some(pp) = &a.post_processing {
        pp.check(h)
            .map_err(|(field, why)| ArtifactError::Inconsistent(format!("{field}: {why}")))?;
    }
    if let Some(r) = &a.model_residual {
        check_residual(r, h)?;
    }
    if let Some(l) = &a.node_limit {
        check_node_limit(l, &a.model)?;
    }
    Ok(())
}

fn bad<T>(msg: String) -> Result<T, ArtifactError> {
    Err(ArtifactError::Inconsistent(msg))
}

/// The version, horizon, heater, model, schedule, site and cost.
fn check_scalars(a: &Artifact) -> Result<(), ArtifactError> {
    if a.format_version != FORMAT_VERSION {
        return bad(format!(
            "payload format_version = {} but this build reads {FORMAT_VERSION}",
            a.format_version
        ));
    }
    let h = a.horizon;
    if h == 0 || h > 24 * 14 {
        return bad(format!("horizon = {h} is outside [1, 336]"));
    }
    if a.u_max_w <= 0.0 {
        return bad(format!("u_max_w = {} is not positive", a.u_max_w));
    }
    // Also model.dt_s, the artifact's one sampling time: positive.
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
    Ok(())
}

/// The RMPC σ against the horizon, the estimator against the model.
fn check_sigma_and_estimator(a: &Artifact) -> Result<(), ArtifactError> {
    let h = a.horizon;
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
    Ok(())
}

/// The state limit names a state of the model, and its bound is one the
/// protocol would accept for that state (the pipe water's range for `pipe`,
/// the temperature range for any other node), so that a plan can keep it.
fn check_node_limit(l: &StateLimit, model: &DiscreteModel) -> Result<(), ArtifactError> {
    if !model.states.contains(&l.state) {
        return bad(format!(
            "node_limit.state = {:?} is not a state of the model ({})",
            l.state,
            model.states.join(", ")
        ));
    }
    let (lo, hi) = if l.state == PIPE_STATE {
        PIPE_RANGE_C
    } else {
        TEMP_RANGE_C
    };
    if !(lo..=hi).contains(&l.max_c) {
        return bad(format!(
            "node_limit.max_c = {} °C is outside [{lo}, {hi}] °C, the range of state {:?}",
            l.max_c, l.state
        ));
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
