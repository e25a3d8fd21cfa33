//! Adaptive θ over the nights (the module docs of [`super`] give the rule
//! and its long-run guarantee): the scale path of each set, and an artifact
//! with its sets' thresholds scaled.

use ddrmpc_online::artifact::{Artifact, SvcSet};
use serde::Serialize;

use super::{DayScores, Night};

/// Bounds of the adaptive scale s (see the module docs).
pub const ACI_SCALE_MIN: f64 = 0.25;
pub const ACI_SCALE_MAX: f64 = 4.0;

/// The adaptive calibration rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Aci {
    /// Step γ of log s per unit of miss-rate gap.
    pub gamma: f64,
    /// Target long-run miss rate (the sets' ε).
    pub target: f64,
}

/// Per-set adaptive scales, one per night.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Scales {
    pub ambient: Vec<f64>,
    pub solar: Vec<f64>,
    pub clear_sky: Vec<f64>,
}

/// The adaptive scales for a sequence of days' relative scores: s_0 = 1,
/// log s_{d+1} = clamp(log s_d + γ (m_d − ε)), m_d the share of day d's
/// scores above s_d (a day without samples leaves s unchanged).
pub fn aci_path(days: &[&[f64]], aci: &Aci) -> Vec<f64> {
    let mut log_s = 0.0f64;
    let mut out = Vec::with_capacity(days.len());
    for day in days {
        let s = log_s.exp();
        out.push(s);
        if !day.is_empty() {
            let miss = day.iter().filter(|&&r| r > s).count() as f64 / day.len() as f64;
            log_s = (log_s + aci.gamma * (miss - aci.target)).clamp(ACI_SCALE_MIN.ln(), ACI_SCALE_MAX.ln());
        }
    }
    out
}

/// Replay the adaptive rule over the nights: the scale each night's set
/// decides with (see the module docs).
pub fn aci_scales(nights: &[Night], aci: &Aci) -> Scales {
    let path = |get: fn(&DayScores) -> &Vec<f64>| {
        let days: Vec<&[f64]> = nights.iter().map(|n| get(&n.scores).as_slice()).collect();
        aci_path(&days, aci)
    };
    Scales {
        ambient: path(|d| &d.ambient),
        solar: path(|d| &d.solar),
        clear_sky: path(|d| &d.clear_sky),
    }
}

/// θ and the calibration scores it is the order statistic of, scaled
/// alike (s > 0), so that the set still validates: the same k*, a set
/// s times as wide in f.
fn scale_set(set: &mut SvcSet, s: f64) {
    set.theta *= s;
    set.calibration_scores.iter_mut().for_each(|c| *c *= s);
    for p in set.prefixes.iter_mut() {
        p.theta *= s;
        p.calibration_scores.iter_mut().for_each(|c| *c *= s);
    }
}

/// `artifact` with each set's θ (and its prefixes') scaled, with the
/// calibration scores they are read from.
pub fn scaled(artifact: &Artifact, ambient: f64, solar: f64, clear_sky: f64) -> Artifact {
    let mut a = artifact.clone();
    scale_set(&mut a.sets.ambient, ambient);
    scale_set(&mut a.sets.solar, solar);
    if let Some(cs) = a.sets.solar_clear_sky.as_mut() {
        scale_set(&mut cs.set, clear_sky);
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aci_steps_by_the_miss_gap_by_hand() {
        let aci = Aci {
            gamma: 0.5,
            target: 0.25,
        };
        // Day 0 at s = 1: 2 of 4 above 1 → log s = 0.5 (0.5 − 0.25) = 0.125.
        // Day 1 at s = e^0.125 ≈ 1.133: scores 1.1 and 0.5 inside, 1.2 and 3 out
        // → miss 0.5 → log s = 0.25. Day 2 empty: unchanged. Day 3 at e^0.25:
        // nothing above → log s = 0.25 − 0.125 = 0.125.
        let days: [&[f64]; 5] = [&[0.5, 0.9, 1.5, 2.0], &[1.1, 1.2, 0.5, 3.0], &[], &[0.1, 0.2], &[]];
        let s = aci_path(&days, &aci);
        let want = [0.0, 0.125, 0.25, 0.25, 0.125].map(f64::exp);
        for (got, want) in s.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{s:?}");
        }
        // Always missing: s climbs to the clamp and stays there.
        let always: Vec<&[f64]> = (0..200).map(|_| &[1e9][..]).collect();
        let s = aci_path(&always, &aci);
        assert!((s[199] - ACI_SCALE_MAX).abs() < 1e-9);
    }
}
