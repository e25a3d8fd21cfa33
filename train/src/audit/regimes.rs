//! The context-conditioned solar sets' audit (ARCHITECTURE §4.7).

use ddrmpc_online::artifact::{Artifact, ClearSkySet, RegimeSet, SolarRegimes};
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
    let ctx = Context {
        lat,
        lon,
        horizon: artifact.horizon,
        train,
        measured,
        train_of: crate::fit::regimes_of(train, lat, lon, reg),
        measured_of: crate::fit::regimes_of(measured, lat, lon, reg),
    };
    let mut out = Vec::new();
    for (g, entry) in SolarRegime::ALL.into_iter().zip(&reg.regimes) {
        let recomputed = ctx.train_of.iter().filter(|&&x| x == g).count();
        let checks = vec![check(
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
        let audit = RegimeAudit {
            regime: g.name(),
            season_hours: entry.season_hours,
            season_hours_recomputed: recomputed,
            measured_hours: ctx.measured_of.iter().filter(|&&x| x == g).count(),
            set: None,
            fallback_reason: String::new(),
            pooled_prefix_coverage: Vec::new(),
            checks,
        };
        out.push(match &entry.set {
            Some(cs) => ctx.with_set(g, cs, audit),
            None => ctx.fallback(g, entry, pooled, audit),
        });
    }
    out
}

/// What every regime's audit is computed from.
struct Context<'a> {
    lat: f64,
    lon: f64,
    horizon: usize,
    train: &'a ErrorSamples,
    measured: &'a ErrorSamples,
    /// The regime of each training-season sample.
    train_of: Vec<SolarRegime>,
    /// The regime of each measured-season sample.
    measured_of: Vec<SolarRegime>,
}

impl Context<'_> {
    /// The clear-sky units of the solar errors of `samples` at `floor` W/m².
    fn units(&self, samples: &ErrorSamples, floor: f64) -> Vec<Vec<f64>> {
        crate::fit::clear_sky_units(&samples.solar, &samples.decision_hours_utc, self.lat, self.lon, floor)
    }

    /// The measured-season rows of `r` in regime `g`.
    fn measured_in(&self, g: SolarRegime, r: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        r.into_iter()
            .zip(&self.measured_of)
            .filter(|(_, &x)| x == g)
            .map(|(u, _)| u)
            .collect()
    }

    /// `audit` completed for regime `g` with a set of its own, `cs`.
    fn with_set(&self, g: SolarRegime, cs: &ClearSkySet, mut audit: RegimeAudit) -> RegimeAudit {
        let r_train = self.units(self.train, cs.floor_w_m2);
        let r_season = self.measured_in(g, self.units(self.measured, cs.floor_w_m2));
        let outside = cs
            .set
            .calib_hours_utc
            .iter()
            .chain(&cs.set.train_hours_utc)
            .filter(|t| {
                self.train
                    .decision_hours_utc
                    .binary_search(t)
                    .map_or(true, |i| self.train_of[i] != g)
            })
            .count();
        audit.checks.push(check(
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
        let name = crate::fit::regime_set_name(g);
        let (set_audit, _) = audit_set(name, &cs.set, self.horizon, self.train, &r_train, &r_season);
        audit.set = Some(set_audit);
        audit
    }

    /// `audit` completed for regime `g`, which falls back to the pooled set.
    fn fallback(&self, g: SolarRegime, entry: &RegimeSet, pooled: &ClearSkySet, mut audit: RegimeAudit) -> RegimeAudit {
        let r_season = self.measured_in(g, self.units(self.measured, pooled.floor_w_m2));
        audit.pooled_prefix_coverage = (1..=pooled.set.prefixes.len())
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
        audit.checks.push(check(
            &format!(
                "regime {}: falls back to the pooled clear-sky set, with a reason",
                g.name()
            ),
            !entry.fallback_reason.is_empty(),
            entry.fallback_reason.clone(),
        ));
        audit.fallback_reason = entry.fallback_reason.clone();
        audit
    }
}
