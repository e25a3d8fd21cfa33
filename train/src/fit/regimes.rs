//! The context-conditioned solar sets (ARCHITECTURE §4.7): each training
//! hour's regime, and one clear-sky-unit set per regime with enough hours.

use super::*;

/// The regime of each of the season's decision hours, from its hour and the
/// forecast of that hour (what the controller sees when it decides).
pub fn regimes_of(samples: &ErrorSamples, latitude_deg: f64, longitude_deg: f64, r: &SolarRegimes) -> Vec<SolarRegime> {
    samples
        .decision_hours_utc
        .iter()
        .zip(&samples.forecast_solar_w_m2)
        .map(|(&t, f)| {
            solar_regime(
                t,
                f[0].max(0.0),
                latitude_deg,
                longitude_deg,
                r.sun_min_w_m2,
                r.clear_index_min,
            )
        })
        .collect()
}

/// Name of a regime's set in summaries and audits.
pub fn regime_set_name(g: SolarRegime) -> &'static str {
    match g {
        SolarRegime::Dark => "solar regime dark (clear-sky units)",
        SolarRegime::Clear => "solar regime sun, forecast clear (clear-sky units)",
        SolarRegime::Cloudy => "solar regime sun, forecast cloudy (clear-sky units)",
    }
}

/// Mondrian sets: for each regime, the seeded split of that regime's own
/// decision hours (the fit's calibration design, seed + 1 + regime index),
/// an SVC-WGIK set in clear-sky units on its training rows and θ per prefix
/// on its calibration rows. A regime whose hours cannot give the
/// calibration samples or `regime_min_train` training samples falls back to
/// the pooled set, and the artifact records why.
pub(super) fn fit_regimes(
    site: &Site,
    samples: &ErrorSamples,
    r: &[Vec<f64>],
    options: &FitOptions,
) -> Result<(SolarRegimes, Vec<RegimeSummary>), FitError> {
    let mut out = SolarRegimes {
        sun_min_w_m2: options.clear_sky_floor_w_m2,
        clear_index_min: options.regime_clear_index_min,
        regimes: Vec::new(),
    };
    let of = regimes_of(samples, site.latitude_deg, site.longitude_deg, &out);
    let mut summaries = Vec::new();
    for g in SolarRegime::ALL {
        let rows: Vec<usize> = (0..of.len()).filter(|&i| of[i] == g).collect();
        let hours: Vec<i64> = rows.iter().map(|&i| samples.decision_hours_utc[i]).collect();
        let units: Vec<Vec<f64>> = rows.iter().map(|&i| r[i].clone()).collect();
        let seed = options.seed.wrapping_add(1 + g.index() as u64);
        let name = regime_set_name(g);
        let fitted = match calibrate::split(&hours, options.calibration, options.horizon, options.max_train, seed) {
            Err(e) => Err(e.to_string()),
            Ok(split) if split.train.len() < options.regime_min_train => Err(format!(
                "{} training samples after removing the calibration windows, {} needed",
                split.train.len(),
                options.regime_min_train
            )),
            Ok(split) => match fit_set(name, &units, &hours, &split, options) {
                Err(FitError::Calibration(e)) => Err(e.to_string()),
                Err(e) => return Err(e),
                Ok((set, summary)) => match column_std(&units, &split.train, name) {
                    Err(e @ FitError::ZeroSigma { .. }) => Err(e.to_string()),
                    Err(e) => return Err(e),
                    Ok(scale) => Ok((
                        ClearSkySet {
                            floor_w_m2: options.clear_sky_floor_w_m2,
                            scale,
                            set,
                        },
                        summary,
                    )),
                },
            },
        };
        let (set, fallback_reason, summary) = match fitted {
            Ok((set, summary)) => (Some(set), String::new(), Ok(summary)),
            Err(why) => (None, why.clone(), Err(why)),
        };
        out.regimes.push(RegimeSet {
            name: g.name().to_string(),
            season_hours: rows.len(),
            set,
            fallback_reason,
        });
        summaries.push((g, summary));
    }
    Ok((out, summaries))
}
