//! Mode `ddrmpc-lead-cs`: the solar sets in clear-sky units (ARCHITECTURE
//! §4.6), whose scale in the LP follows the clear-sky irradiance of each
//! lead's hour.

use super::io::{artifact_error, StepError};
use crate::artifact::Artifact;
use crate::mode::Mode;
use crate::sets::WScale;

/// Per-step solar scale of clear-sky-unit sets: w_sol,k = n_k(t) r_k and the
/// LP's w̃_k = r_k / σ_r,k, so s_k(t) = n_k(t) σ_r,k.
#[derive(Debug, Clone)]
pub(super) struct ClearSkyScale {
    latitude_deg: f64,
    longitude_deg: f64,
    floor_w_m2: f64,
    dt_s: i64,
    sigma_r: Vec<f64>,
    /// n_k(t) of the last step [W/m² per unit of r].
    pub(super) normaliser: Vec<f64>,
}

impl ClearSkyScale {
    pub(super) fn update(&mut self, time_utc: i64) {
        for (k, n) in self.normaliser.iter_mut().enumerate() {
            *n = crate::solar::clear_sky_normaliser_w_m2(
                time_utc + k as i64 * self.dt_s,
                self.latitude_deg,
                self.longitude_deg,
                self.floor_w_m2,
            );
        }
    }

    /// s_k(t) = n_k(t) σ_r,k of the last [`update`](Self::update) into `out`.
    pub(super) fn write_scale(&self, out: &mut [f64]) {
        for ((s, n), sigma) in out.iter_mut().zip(&self.normaliser).zip(&self.sigma_r) {
            *s = n * sigma;
        }
    }
}

/// Mode `ddrmpc-lead-cs`: the scale of the artifact's clear-sky set, its
/// night value (n = floor) written into the solar half of `scale` until the
/// first step; `None` in every other mode.
pub(super) fn clear_sky_scale(
    artifact: &Artifact,
    mode: Mode,
    scale: &mut WScale,
) -> Result<Option<ClearSkyScale>, StepError> {
    let h = artifact.horizon;
    Ok(match (mode, &artifact.sets.solar_clear_sky) {
        (Mode::DdrmpcLeadCs, None) => {
            return Err(artifact_error(
                "sets.solar_clear_sky",
                "is absent: the artifact has no clear-sky-unit solar set (refit to use ddrmpc-lead-cs)",
            ))
        }
        (Mode::DdrmpcLeadCs, Some(cs)) => {
            if cs.scale.len() != h || cs.scale.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(artifact_error(
                    "sets.solar_clear_sky.scale",
                    format!("needs {h} positive finite entries"),
                ));
            }
            if !(cs.floor_w_m2.is_finite() && cs.floor_w_m2 > 0.0) {
                return Err(artifact_error(
                    "sets.solar_clear_sky.floor_w_m2",
                    "is not a positive number",
                ));
            }
            // Until the first step: the night scale n = floor.
            let c = ClearSkyScale {
                latitude_deg: artifact.site.latitude_deg,
                longitude_deg: artifact.site.longitude_deg,
                floor_w_m2: cs.floor_w_m2,
                dt_s: artifact.model.dt_s.round() as i64,
                sigma_r: cs.scale.clone(),
                normaliser: vec![cs.floor_w_m2; h],
            };
            c.write_scale(&mut scale.s[h..]);
            Some(c)
        }
        _ => None,
    })
}
