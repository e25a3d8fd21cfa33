//! What an answer line holds: the decision, the artifact that made it, and
//! with `--explain` the plan and the step's inputs; or the error.

use serde::Serialize;
use serde_json::Value;

use crate::artifact::Artifact;
use crate::encoding::hex;
use crate::mos::Applied;

#[derive(Serialize)]
pub(super) struct Answer<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) id: Option<&'a Value>,
    pub(super) heating_w: f64,
    pub(super) status: &'static str,
    pub(super) predicted_air_c: &'a [f64],
    pub(super) worst_case_air_c: &'a [f64],
    /// Pipe-heated models: the plan's water temperature at the end of the
    /// coming step, the setpoint of the climate computer's boiler loop
    /// ([`crate::setpoint`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) pipe_setpoint_c: Option<f64>,
    /// `"supervise": true`: the margin the climate computer's loop adds to
    /// its own for the coming step ([`crate::setpoint::risk_margin_k`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) air_margin_k: Option<f64>,
    pub(super) solve_ms: f64,
    pub(super) iterations: u32,
    /// Which artifact decided.
    pub(super) artifact: &'a ArtifactId,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) estimator: Option<&'static str>,
    /// With a post-processing in the artifact: which forecast the step used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) forecast: Option<String>,
    /// Mode `ddrmpc-regime`: the decision hour's regime.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) regime: Option<&'static str>,
    /// Mode `ddrmpc-regime`: "own" when the regime's set decided, "pooled"
    /// when the regime had too few samples for one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) regime_set: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) policy: Option<PolicyAnswer<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) state_c: Option<&'a [f64]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) floors_c: Option<&'a [f64]>,
    /// The model residual's δ_k the plan added to `floors_c`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) floor_raise_k: Option<&'a [f64]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) forecast_ghi_w_m2: Option<&'a [f64]>,
}

#[derive(Serialize)]
pub(super) struct PolicyAnswer<'a> {
    pub(super) h: &'a [f64],
    #[serde(rename = "M")]
    pub(super) m: &'a [Vec<f64>],
}

#[derive(Serialize)]
pub(super) struct ErrorAnswer<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) id: Option<&'a Value>,
    pub(super) error: &'a str,
    pub(super) artifact: &'a ArtifactId,
}

/// Hex digits of the file's SHA-256 an answer carries: 64 bits, plenty to
/// tell a site's artifacts apart, short enough to read in a log.
pub const ARTIFACT_ID_HEX: usize = 16;

/// The `"artifact"` of every answer: which artifact decided.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ArtifactId {
    /// The first [`ARTIFACT_ID_HEX`] hex digits of the SHA-256 of the
    /// artifact file's bytes (header and payload).
    pub sha256: String,
    /// The artifact's `provenance.created_at_utc`.
    pub created_at_utc: String,
}

impl ArtifactId {
    pub fn new(file_sha256: &[u8; 32], artifact: &Artifact) -> ArtifactId {
        let mut sha256 = hex(file_sha256);
        sha256.truncate(ARTIFACT_ID_HEX);
        ArtifactId {
            sha256,
            created_at_utc: artifact.provenance.created_at_utc.clone(),
        }
    }
}

impl std::fmt::Display for ArtifactId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "artifact {} (created {})", self.sha256, self.created_at_utc)
    }
}

/// The answer's `"forecast"`: what the step planned with. The sets of an
/// artifact with a post-processing were calibrated on post-processed errors,
/// so a provider forecast is said to be one.
pub(super) fn forecast_note(a: Applied) -> String {
    match (a.temp, a.solar) {
        (true, true) => "post-processed".into(),
        (false, false) => {
            "provider (no measured_temp_c, no measured_ghi_w_m2: the sets were calibrated on post-processed forecasts)"
                .into()
        }
        (true, false) => {
            "post-processed temp_c, provider ghi (no measured_ghi_w_m2: the sets were calibrated on post-processed forecasts)"
                .into()
        }
        (false, true) => {
            "provider temp_c (no measured_temp_c: the sets were calibrated on post-processed forecasts), post-processed ghi"
                .into()
        }
    }
}
