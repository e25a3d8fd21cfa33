//! Post-processing of the provider's forecast (model output statistics, MOS,
//! ARCHITECTURE §3.5): per lead k, a linear model fitted offline on the
//! training season maps what is known at decision time t — the provider's
//! forecast of the valid hour t + k, the measurement of the previous hour
//! t − 1 and the clear-sky irradiance — to the forecast the controller plans
//! with and the sets were learned on.
//!
//! The same function, [`PostProcessing::apply`], writes the post-processed
//! archive the sets are fitted on (`ddrmpc-train`), drives the closed-loop
//! evaluation, and serves each request of the deployed controller, so the
//! three see the same numbers bit for bit.
//!
//! Measurements (of the hour before the decision hour t):
//! - `ghi_w_m2`: the mean global horizontal irradiance over [t − 1, t), the
//!   greenhouse's pyranometer;
//! - `temp_c`: the ambient reading stamped t − 1 (the same hour the baseline
//!   forecaster persists from).
//!
//! The clear-sky index of the previous hour is κ = G(t−1) / max(R0(t−1),
//! floor), clipped to [0, [`MAX_CLEAR_SKY_INDEX`]]; the previous hour is
//! *sunlit* when R0(t−1) ≥ floor. Solar forecasts are clipped at 0. Every
//! solar feature is 0 when the sun is down in the valid hour (R0 = 0 and a
//! Kasten–Czeplak provider forecast of 0), so the post-processed forecast is
//! exactly 0 at night.

use serde::{Deserialize, Serialize};

use crate::solar::{clear_sky_w_m2, hour_mean_elevation_deg};

/// Largest clear-sky index carried forward (cloud enhancement is real, but
/// a twilight ratio of two small numbers is not).
pub const MAX_CLEAR_SKY_INDEX: f64 = 1.5;

/// One regressor of the temperature model of a lead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TempFeature {
    /// 1 [K].
    Intercept,
    /// The provider's temperature forecast of the valid hour [°C].
    Provider,
    /// The ambient reading of hour t − 1 [°C].
    LastTemp,
    /// Clear-sky irradiance of the valid hour [kW/m²] (the diurnal cycle).
    ClearSkyKw,
}

/// One regressor of the solar model of a lead, all in W/m².
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolarFeature {
    /// R0(t + k), the clear-sky irradiance of the valid hour.
    ClearSky,
    /// The provider's irradiance forecast of the valid hour.
    Provider,
    /// κ(t − 1) · R0(t + k) when hour t − 1 was sunlit, else 0 (smart persistence).
    SmartPersistence,
    /// R0(t + k) when hour t − 1 was not sunlit, else 0.
    ClearSkyIfDarkBefore,
    /// The provider's forecast when hour t − 1 was not sunlit, else 0.
    ProviderIfDarkBefore,
}

impl TempFeature {
    pub fn name(self) -> &'static str {
        match self {
            TempFeature::Intercept => "intercept",
            TempFeature::Provider => "provider_temp_c",
            TempFeature::LastTemp => "last_temp_c",
            TempFeature::ClearSkyKw => "clear_sky_kw_m2",
        }
    }
}

impl SolarFeature {
    pub fn name(self) -> &'static str {
        match self {
            SolarFeature::ClearSky => "clear_sky",
            SolarFeature::Provider => "provider_ghi",
            SolarFeature::SmartPersistence => "smart_persistence",
            SolarFeature::ClearSkyIfDarkBefore => "clear_sky_if_dark_before",
            SolarFeature::ProviderIfDarkBefore => "provider_ghi_if_dark_before",
        }
    }
}

/// The fitted post-processing carried in the artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PostProcessing {
    /// Regressors of every lead's temperature model.
    pub temp_features: Vec<TempFeature>,
    /// `temp_coef[k][j]`: coefficient of `temp_features[j]` at lead k.
    pub temp_coef: Vec<Vec<f64>>,
    pub solar_features: Vec<SolarFeature>,
    pub solar_coef: Vec<Vec<f64>>,
    /// The floor of the previous hour's clear-sky normaliser [W/m²] (and the
    /// sun-up threshold for "sunlit").
    pub floor_w_m2: f64,
    /// How it was fitted: training hours, held-out calibration hours, the
    /// candidate feature sets and their validation scores.
    pub provenance: Vec<(String, String)>,
    /// Decision hours held out of the fit [Unix s]: the calibration hours of
    /// the fixed and the daily calibration designs; no issue within H hours
    /// of one of them was fitted on, so the calibration samples of the sets
    /// are independent of the post-processing.
    pub held_out_hours_utc: Vec<i64>,
}

/// The previous hour's measurements a request may carry.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measured {
    pub temp_c: Option<f64>,
    pub ghi_w_m2: Option<f64>,
}

/// What [`PostProcessing::apply`] did to each variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Applied {
    /// The temperature forecast is post-processed (else the provider's).
    pub temp: bool,
    pub solar: bool,
}

/// Everything about the hour t − 1 and the valid hours the solar features need.
#[derive(Debug, Clone, Copy)]
struct SunBefore {
    sunlit: bool,
    index: f64,
}

/// Clear-sky irradiance R0 of the hour starting at `hour_start_utc` [W/m²].
pub fn clear_sky_of_hour(hour_start_utc: i64, latitude_deg: f64, longitude_deg: f64) -> f64 {
    clear_sky_w_m2(hour_mean_elevation_deg(hour_start_utc, latitude_deg, longitude_deg))
}

fn sun_before(time_utc: i64, ghi_before: f64, lat: f64, lon: f64, floor: f64) -> SunBefore {
    let r0 = clear_sky_of_hour(time_utc - 3600, lat, lon);
    SunBefore {
        sunlit: r0 >= floor,
        index: (ghi_before / r0.max(floor)).clamp(0.0, MAX_CLEAR_SKY_INDEX),
    }
}

impl SolarFeature {
    fn value(self, r0: f64, provider: f64, before: SunBefore) -> f64 {
        match self {
            SolarFeature::ClearSky => r0,
            SolarFeature::Provider => provider,
            SolarFeature::SmartPersistence if before.sunlit => before.index * r0,
            SolarFeature::SmartPersistence => 0.0,
            SolarFeature::ClearSkyIfDarkBefore if before.sunlit => 0.0,
            SolarFeature::ClearSkyIfDarkBefore => r0,
            SolarFeature::ProviderIfDarkBefore if before.sunlit => 0.0,
            SolarFeature::ProviderIfDarkBefore => provider,
        }
    }
}

impl TempFeature {
    fn value(self, provider: f64, last_temp_c: f64, r0: f64) -> f64 {
        match self {
            TempFeature::Intercept => 1.0,
            TempFeature::Provider => provider,
            TempFeature::LastTemp => last_temp_c,
            TempFeature::ClearSkyKw => r0 / 1e3,
        }
    }
}

/// One lead of one decision hour, as the solar regressors see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolarLead {
    /// Decision hour t [Unix s].
    pub time_utc: i64,
    /// Lead k: the valid hour is t + k h.
    pub lead: usize,
    /// The provider's irradiance forecast of the valid hour [W/m²].
    pub provider_w_m2: f64,
    /// Mean measured irradiance over [t − 1, t) [W/m²].
    pub ghi_before_w_m2: f64,
}

/// The regressors of the solar model at one lead.
pub fn solar_regressors(
    features: &[SolarFeature],
    at: SolarLead,
    (lat, lon): (f64, f64),
    floor_w_m2: f64,
    out: &mut Vec<f64>,
) {
    let before = sun_before(at.time_utc, at.ghi_before_w_m2, lat, lon, floor_w_m2);
    let r0 = clear_sky_of_hour(at.time_utc + 3600 * at.lead as i64, lat, lon);
    out.clear();
    out.extend(features.iter().map(|f| f.value(r0, at.provider_w_m2.max(0.0), before)));
}

/// The regressors of the temperature model at lead `k`.
pub fn temp_regressors(
    features: &[TempFeature],
    time_utc: i64,
    k: usize,
    provider_c: f64,
    last_temp_c: f64,
    (lat, lon): (f64, f64),
    out: &mut Vec<f64>,
) {
    let r0 = clear_sky_of_hour(time_utc + 3600 * k as i64, lat, lon);
    out.clear();
    out.extend(features.iter().map(|f| f.value(provider_c, last_temp_c, r0)));
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl PostProcessing {
    /// Number of leads the model covers.
    pub fn horizon(&self) -> usize {
        self.solar_coef.len()
    }

    /// Post-process the provider's forecast of decision hour `time_utc`
    /// (`temp_c` and `ghi_w_m2`, H leads each) in place, each variable whose
    /// measurement is given; the other keeps the provider's forecast.
    pub fn apply(
        &self,
        time_utc: i64,
        location: (f64, f64),
        measured: Measured,
        temp_c: &mut [f64],
        ghi_w_m2: &mut [f64],
    ) -> Applied {
        let mut x = Vec::with_capacity(self.solar_features.len().max(self.temp_features.len()));
        let ghi_before = measured.ghi_w_m2.filter(|g| g.is_finite());
        if let Some(g) = ghi_before {
            for (k, (v, coef)) in ghi_w_m2.iter_mut().zip(&self.solar_coef).enumerate() {
                let at = SolarLead {
                    time_utc,
                    lead: k,
                    provider_w_m2: *v,
                    ghi_before_w_m2: g,
                };
                solar_regressors(&self.solar_features, at, location, self.floor_w_m2, &mut x);
                let y = dot(coef, &x);
                *v = if y > 0.0 { y } else { 0.0 };
            }
        }
        let temp_before = measured.temp_c.filter(|t| t.is_finite());
        if let Some(last) = temp_before {
            for (k, (v, coef)) in temp_c.iter_mut().zip(&self.temp_coef).enumerate() {
                temp_regressors(&self.temp_features, time_utc, k, *v, last, location, &mut x);
                *v = dot(coef, &x);
            }
        }
        Applied {
            temp: temp_before.is_some(),
            solar: ghi_before.is_some(),
        }
    }

    /// The smart-persistence reference forecaster (ARCHITECTURE §3.5): the
    /// provider's temperature, and for solar the previous hour's clear-sky
    /// index carried forward (the provider's forecast after a dark hour).
    pub fn smart_persistence(horizon: usize, floor_w_m2: f64) -> PostProcessing {
        PostProcessing {
            temp_features: vec![TempFeature::Provider],
            temp_coef: vec![vec![1.0]; horizon],
            solar_features: vec![SolarFeature::SmartPersistence, SolarFeature::ProviderIfDarkBefore],
            solar_coef: vec![vec![1.0, 1.0]; horizon],
            floor_w_m2,
            provenance: vec![("kind".into(), "smart persistence (fixed, not fitted)".into())],
            held_out_hours_utc: Vec::new(),
        }
    }

    /// Every number that must be finite, with its field name.
    pub fn numbers(&self) -> impl Iterator<Item = (String, f64)> + '_ {
        let t = self.temp_coef.iter().enumerate().flat_map(|(k, row)| {
            row.iter()
                .enumerate()
                .map(move |(j, &c)| (format!("post_processing.temp_coef[{k}][{j}]"), c))
        });
        let s = self.solar_coef.iter().enumerate().flat_map(|(k, row)| {
            row.iter()
                .enumerate()
                .map(move |(j, &c)| (format!("post_processing.solar_coef[{k}][{j}]"), c))
        });
        t.chain(s).chain(std::iter::once((
            "post_processing.floor_w_m2".to_string(),
            self.floor_w_m2,
        )))
    }

    /// Shape checks: one coefficient row per lead, one coefficient per feature.
    pub fn check(&self, horizon: usize) -> Result<(), (String, String)> {
        let err = |f: &str, r: String| Err((format!("post_processing.{f}"), r));
        if self.temp_coef.len() != horizon || self.solar_coef.len() != horizon {
            return err(
                "temp_coef",
                format!(
                    "{} temperature and {} solar coefficient rows, expected one per lead ({horizon})",
                    self.temp_coef.len(),
                    self.solar_coef.len()
                ),
            );
        }
        if self.temp_features.is_empty() || self.solar_features.is_empty() {
            return err("temp_features", "a model needs at least one feature".into());
        }
        for (k, row) in self.temp_coef.iter().enumerate() {
            if row.len() != self.temp_features.len() {
                return err(
                    &format!("temp_coef[{k}]"),
                    format!("{} coefficients for {} features", row.len(), self.temp_features.len()),
                );
            }
        }
        for (k, row) in self.solar_coef.iter().enumerate() {
            if row.len() != self.solar_features.len() {
                return err(
                    &format!("solar_coef[{k}]"),
                    format!("{} coefficients for {} features", row.len(), self.solar_features.len()),
                );
            }
        }
        if self.floor_w_m2.is_nan() || self.floor_w_m2 <= 0.0 {
            return err("floor_w_m2", format!("{} must be positive", self.floor_w_m2));
        }
        if self.held_out_hours_utc.windows(2).any(|w| w[0] >= w[1]) {
            return err("held_out_hours_utc", "must increase strictly".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NYC: (f64, f64) = (40.64, -73.76);
    // 2017-03-15T17:00:00Z: 12:00 EST, the sun high; the hour before sunlit.
    const NOON: i64 = 1_489_597_200;

    #[test]
    fn smart_persistence_by_hand() {
        let pp = PostProcessing::smart_persistence(2, 50.0);
        let r_before = clear_sky_of_hour(NOON - 3600, NYC.0, NYC.1);
        let r0 = clear_sky_of_hour(NOON, NYC.0, NYC.1);
        let r1 = clear_sky_of_hour(NOON + 3600, NYC.0, NYC.1);
        assert!(r_before > 300.0 && r0 > 300.0, "{r_before} {r0}");
        let g_before = 0.5 * r_before;
        let mut temp = [3.0, 4.0];
        let mut ghi = [100.0, 100.0];
        let m = Measured {
            temp_c: Some(-1.0),
            ghi_w_m2: Some(g_before),
        };
        let a = pp.apply(NOON, NYC, m, &mut temp, &mut ghi);
        assert_eq!(
            a,
            Applied {
                temp: true,
                solar: true
            }
        );
        assert_eq!(temp, [3.0, 4.0], "the provider's temperature");
        assert!(
            (ghi[0] - 0.5 * r0).abs() < 1e-9 && (ghi[1] - 0.5 * r1).abs() < 1e-9,
            "{ghi:?}"
        );
    }

    #[test]
    fn dark_before_uses_the_provider_and_night_is_zero() {
        let pp = PostProcessing::smart_persistence(1, 50.0);
        // 2017-03-15T05:00:00Z: midnight EST.
        let night = NOON - 12 * 3600;
        let mut ghi = [0.0];
        let mut temp = [0.0];
        pp.apply(
            night,
            NYC,
            Measured {
                temp_c: None,
                ghi_w_m2: Some(20.0),
            },
            &mut temp,
            &mut ghi,
        );
        assert_eq!(ghi, [0.0]);
        // A fitted model with an intercept-like clear-sky term is still 0 at night.
        let fitted = PostProcessing {
            solar_features: vec![
                SolarFeature::ClearSky,
                SolarFeature::Provider,
                SolarFeature::SmartPersistence,
            ],
            solar_coef: vec![vec![0.3, 0.4, 0.5]],
            ..pp.clone()
        };
        let mut ghi = [0.0];
        fitted.apply(
            night,
            NYC,
            Measured {
                temp_c: None,
                ghi_w_m2: Some(20.0),
            },
            &mut temp,
            &mut ghi,
        );
        assert_eq!(ghi[0].to_bits(), 0.0_f64.to_bits());
    }

    #[test]
    fn missing_measurements_keep_the_provider() {
        let pp = PostProcessing {
            temp_features: vec![TempFeature::Intercept, TempFeature::Provider, TempFeature::LastTemp],
            temp_coef: vec![vec![0.5, 0.5, 0.5]],
            ..PostProcessing::smart_persistence(1, 50.0)
        };
        let (mut temp, mut ghi) = ([2.0], [400.0]);
        let a = pp.apply(NOON, NYC, Measured::default(), &mut temp, &mut ghi);
        assert_eq!(
            (a, temp, ghi),
            (
                Applied {
                    temp: false,
                    solar: false
                },
                [2.0],
                [400.0]
            )
        );
        let a = pp.apply(
            NOON,
            NYC,
            Measured {
                temp_c: Some(4.0),
                ghi_w_m2: None,
            },
            &mut temp,
            &mut ghi,
        );
        assert_eq!(
            (a, temp, ghi),
            (
                Applied {
                    temp: true,
                    solar: false
                },
                [3.5],
                [400.0]
            )
        );
    }

    #[test]
    fn shape_checks_name_the_field() {
        let mut pp = PostProcessing::smart_persistence(3, 50.0);
        assert!(pp.check(3).is_ok());
        assert!(pp.check(2).unwrap_err().1.contains("one per lead (2)"));
        pp.solar_coef[1].push(0.0);
        assert_eq!(pp.check(3).unwrap_err().0, "post_processing.solar_coef[1]");
    }
}
