//! The audit of an artifact's model-residual bound (ARCHITECTURE §4.8): the
//! log is the recorded one, the bound recomputes exactly from it, and its
//! coverage on every residual hour of the log does not contradict 1 − ε.

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::{hex, sha256};

use super::{check, coverage, coverage_check, Check};
use crate::residual::{holds, recompute, residual_hours, ResidualOptions};

/// The audit's checks of an artifact's bound: the log is the recorded one,
/// the bound recomputes exactly from it, and its coverage on every residual
/// hour of the log does not contradict 1 − ε.
pub(super) fn model_residual_checks(artifact: &Artifact) -> Vec<Check> {
    let Some(m) = &artifact.model_residual else {
        return Vec::new();
    };
    let path = std::path::Path::new(&m.log.path);
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            return vec![check(
                "the model-residual log is readable",
                false,
                format!("{}: {e}", m.log.path),
            )]
        }
    };
    let digest = hex(&sha256(&bytes));
    let mut checks = vec![check(
        "the model-residual log is the one recorded",
        digest == m.log.sha256,
        format!("{}: SHA-256 {digest}, recorded {}", m.log.path, m.log.sha256),
    )];
    let log = match crate::formats::log::parse_log(path, &bytes) {
        Ok(l) => l,
        Err(e) => {
            checks.push(check("the model-residual log parses", false, e.to_string()));
            return checks;
        }
    };
    let options = ResidualOptions {
        epsilon: m.epsilon,
        beta: m.beta,
        seed: artifact.provenance.seed,
        ..ResidualOptions::default()
    };
    let from = m.out_of_sample_from_utc.unwrap_or(i64::MIN);
    let hours = residual_hours(artifact, &log, from, &options);
    match recompute(artifact, &log, &bytes, m.out_of_sample_from_utc, &options) {
        Ok(again) => {
            let same = again == *m;
            checks.push(check(
                "the model-residual bound recomputes from the log",
                same,
                if same {
                    format!(
                        "θ = {} from {} calibration hours, δ_k identical",
                        m.theta,
                        m.calibration_scores.len()
                    )
                } else {
                    format!(
                        "recomputed θ = {}, δ_k = {:?}; recorded θ = {}, δ_k = {:?}",
                        again.theta, again.floor_raise_k, m.theta, m.floor_raise_k
                    )
                },
            ));
        }
        Err(e) => checks.push(check(
            "the model-residual bound recomputes from the log",
            false,
            e.to_string(),
        )),
    }
    let flags: Vec<bool> = hours.iter().map(|r| holds(m, r)).collect();
    checks.push(coverage_check(
        "the model-residual bound on the log's residual hours",
        &coverage(&flags),
        m.epsilon,
    ));
    checks
}
