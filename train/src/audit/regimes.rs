//! The context-conditioned solar sets' audit (ARCHITECTURE §4.7).

use ddrmpc_online::artifact::{Artifact, ClearSkySet, SolarRegimes};
use ddrmpc_online::solar::SolarRegime;

use super::sets::audit_set;
use super::{check, coverage, RegimeAudit};
use crate::samples::ErrorSamples;

/// Each regime of `reg`: its set audited on its own hours (calibration
/// recomputed, every training and calibration hour checked to lie in the
/// regime, coverage per prefix on the measured season's hours of the
/// regime), or for a fallback regime the pooled set's coverage there.
pub(super) fn audit_regimes(
    artifact: &Artifact,
    reg: &SolarRegimes,
    pooled: &ClearSkySet,
    train: &ErrorSamples,
    measured: &ErrorSamples,
) -> Vec<RegimeAudit> {
    let (lat, lon) = (artifact.site.latitude_deg, artifact.site.longitude_deg);
    let h = artifact.horizon;
    let train_of = crate::fit::regimes_of(train, lat, lon, reg);
    let measured_of = crate::fit::regimes_of(measured, lat, lon, reg);
    let units = |samples: &ErrorSamples, floor: f64| {
        crate::fit::clear_sky_units(&samples.solar, &samples.decision_hours_utc, lat, lon, floor)
    };
    let mut out = Vec::new();
    for (g, entry) in SolarRegime::ALL.into_iter().zip(&reg.regimes) {
        let recomputed = train_of.iter().filter(|&&x| x == g).count();
        let mut checks = vec![check(
            &format!(
                "regime {}: recorded training-season hours equal the recomputed count",
                g.name()
            ),
            recomputed == entry.season_hours && entry.name == g.name(),
            format!(
                "{:?}: recorded {}, recomputed {recomputed}",
                entry.name, entry.season_hours
            ),
        )];
        let in_regime = |flags: &[SolarRegime], r: Vec<Vec<f64>>| -> Vec<Vec<f64>> {
            r.into_iter()
                .zip(flags)
                .filter(|(_, &x)| x == g)
                .map(|(u, _)| u)
                .collect()
        };
        let measured_hours = measured_of.iter().filter(|&&x| x == g).count();
        match &entry.set {
            Some(cs) => {
                let r_train = units(train, cs.floor_w_m2);
                let r_season = in_regime(&measured_of, units(measured, cs.floor_w_m2));
                let outside = cs
                    .set
                    .calib_hours_utc
                    .iter()
                    .chain(&cs.set.train_hours_utc)
                    .filter(|t| {
                        train
                            .decision_hours_utc
                            .binary_search(t)
                            .map_or(true, |i| train_of[i] != g)
                    })
                    .count();
                checks.push(check(
                    &format!(
                        "regime {}: every training and calibration hour lies in the regime",
                        g.name()
                    ),
                    outside == 0,
                    format!(
                        "{outside} of {} hours outside the regime or without a sample",
                        cs.set.calib_hours_utc.len() + cs.set.train_hours_utc.len()
                    ),
                ));
                let (set_audit, _) = audit_set(crate::fit::regime_set_name(g), &cs.set, h, train, &r_train, &r_season);
                out.push(RegimeAudit {
                    regime: g.name(),
                    season_hours: entry.season_hours,
                    season_hours_recomputed: recomputed,
                    measured_hours,
                    set: Some(set_audit),
                    fallback_reason: String::new(),
                    pooled_prefix_coverage: Vec::new(),
                    checks,
                });
            }
            None => {
                let r_season = in_regime(&measured_of, units(measured, pooled.floor_w_m2));
                let pooled_prefix_coverage = (1..=pooled.set.prefixes.len())
                    .map(|k| {
                        let view = pooled.set.prefix_set(k);
                        coverage(
                            &r_season
                                .iter()
                                .map(|u| view.score(&u[..k]) <= view.theta)
                                .collect::<Vec<_>>(),
                        )
                    })
                    .collect();
                checks.push(check(
                    &format!(
                        "regime {}: falls back to the pooled clear-sky set, with a reason",
                        g.name()
                    ),
                    !entry.fallback_reason.is_empty(),
                    entry.fallback_reason.clone(),
                ));
                out.push(RegimeAudit {
                    regime: g.name(),
                    season_hours: entry.season_hours,
                    season_hours_recomputed: recomputed,
                    measured_hours,
                    set: None,
                    fallback_reason: entry.fallback_reason.clone(),
                    pooled_prefix_coverage,
                    checks,
                });
            }
        }
    }
    out
}
