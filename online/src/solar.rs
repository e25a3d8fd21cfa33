//! Solar elevation from UTC time and position, and hourly global horizontal
//! irradiance from cloud cover (ARCHITECTURE §3.2).
//!
//! Position: the NOAA Solar Calculator spreadsheet equations (declination,
//! equation of time, hour angle; J. Meeus, *Astronomical Algorithms*), without
//! atmospheric refraction. Irradiance: Kasten & Czeplak (1980), *Solar and
//! terrestrial radiation dependent on the amount and type of cloud*, Solar
//! Energy 24, as used by Chen & You (their Eqs. 4–5):
//! R0 = 990·sin φ̄ − 30 (clipped at 0), R = R0·(1 − 0.75·(n/8)^3.4).

/// Solar elevation angle [degrees] at Unix time `t_utc` for a site at
/// `latitude_deg` (north positive) and `longitude_deg` (east positive).
pub fn elevation_deg(t_utc: i64, latitude_deg: f64, longitude_deg: f64) -> f64 {
    let jd = t_utc as f64 / 86_400.0 + 2_440_587.5;
    let jc = (jd - 2_451_545.0) / 36_525.0;
    let l0 = (280.46646 + jc * (36000.76983 + jc * 0.0003032)).rem_euclid(360.0);
    let m = 357.52911 + jc * (35999.05029 - 0.0001537 * jc);
    let e = 0.016708634 - jc * (0.000042037 + 0.0000001267 * jc);
    let mr = m.to_radians();
    let center = mr.sin() * (1.914602 - jc * (0.004817 + 0.000014 * jc))
        + (2.0 * mr).sin() * (0.019993 - 0.000101 * jc)
        + (3.0 * mr).sin() * 0.000289;
    let true_long = l0 + center;
    let omega = (125.04 - 1934.136 * jc).to_radians();
    let app_long = true_long - 0.00569 - 0.00478 * omega.sin();
    let mean_obliq = 23.0 + (26.0 + (21.448 - jc * (46.815 + jc * (0.00059 - jc * 0.001813))) / 60.0) / 60.0;
    let obliq = (mean_obliq + 0.00256 * omega.cos()).to_radians();
    let decl = (obliq.sin() * app_long.to_radians().sin()).asin();
    let y = (obliq / 2.0).tan().powi(2);
    let l0r = l0.to_radians();
    let eq_time_min = 4.0
        * (y * (2.0 * l0r).sin() - 2.0 * e * mr.sin() + 4.0 * e * y * mr.sin() * (2.0 * l0r).cos()
            - 0.5 * y * y * (4.0 * l0r).sin()
            - 1.25 * e * e * (2.0 * mr).sin())
        .to_degrees();
    let minutes_utc = t_utc.rem_euclid(86_400) as f64 / 60.0;
    let true_solar_min = (minutes_utc + eq_time_min + 4.0 * longitude_deg).rem_euclid(1440.0);
    let hour_angle = if true_solar_min / 4.0 < 0.0 {
        true_solar_min / 4.0 + 180.0
    } else {
        true_solar_min / 4.0 - 180.0
    };
    let lat = latitude_deg.to_radians();
    let cos_zenith = lat.sin() * decl.sin() + lat.cos() * decl.cos() * hour_angle.to_radians().cos();
    90.0 - cos_zenith.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Clear-sky irradiance R0 [W/m²] for a mean solar elevation [degrees].
pub fn clear_sky_w_m2(mean_elevation_deg: f64) -> f64 {
    (990.0 * mean_elevation_deg.to_radians().sin() - 30.0).max(0.0)
}

/// Kasten–Czeplak cloud factor 1 − 0.75·(n/8)^3.4 for `okta` in [0, 8] (clamped).
pub fn cloud_factor(okta: f64) -> f64 {
    1.0 - 0.75 * (okta.clamp(0.0, 8.0) / 8.0).powf(3.4)
}

/// Mean solar elevation over the hour [t, t + 1 h): the mean of the
/// elevations at its start and end (ARCHITECTURE §3.2).
pub fn hour_mean_elevation_deg(hour_start_utc: i64, latitude_deg: f64, longitude_deg: f64) -> f64 {
    0.5 * (elevation_deg(hour_start_utc, latitude_deg, longitude_deg)
        + elevation_deg(hour_start_utc + 3600, latitude_deg, longitude_deg))
}

/// Global horizontal irradiance [W/m²] over the hour starting at
/// `hour_start_utc` under `okta` eighths of cloud cover.
pub fn ghi_from_cloud_w_m2(hour_start_utc: i64, okta: f64, latitude_deg: f64, longitude_deg: f64) -> f64 {
    clear_sky_w_m2(hour_mean_elevation_deg(hour_start_utc, latitude_deg, longitude_deg)) * cloud_factor(okta)
}

/// Normaliser n [W/m²] of the solar error of the hour starting at
/// `hour_start_utc` for clear-sky-unit sets ([`crate::artifact::ClearSkySet`]):
/// max(R0, `floor_w_m2`) with R0 the clear-sky irradiance of that hour.
pub fn clear_sky_normaliser_w_m2(hour_start_utc: i64, latitude_deg: f64, longitude_deg: f64, floor_w_m2: f64) -> f64 {
    clear_sky_w_m2(hour_mean_elevation_deg(hour_start_utc, latitude_deg, longitude_deg)).max(floor_w_m2)
}

/// Regime of a decision hour for context-conditioned solar sets
/// ([`crate::artifact::SolarRegimes`]), from what is known when the decision
/// is made: the hour and the forecast of its irradiance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SolarRegime {
    /// The clear-sky irradiance of the decision hour is below the sun threshold.
    Dark,
    /// Sun up and the forecast of the decision hour at least the clear
    /// fraction of the clear sky.
    Clear,
    /// Sun up, forecast below the clear fraction.
    Cloudy,
}

impl SolarRegime {
    /// Every regime, in the order of `SolarRegimes::regimes`.
    pub const ALL: [SolarRegime; 3] = [SolarRegime::Dark, SolarRegime::Clear, SolarRegime::Cloudy];

    pub fn name(self) -> &'static str {
        match self {
            SolarRegime::Dark => "dark",
            SolarRegime::Clear => "sun, forecast clear",
            SolarRegime::Cloudy => "sun, forecast cloudy",
        }
    }

    /// Position in [`SolarRegime::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// The regime of decision hour `hour_start_utc` with forecast irradiance
/// `forecast_w_m2` for that hour: dark when R0 < `sun_min_w_m2`, else clear
/// when the forecast is at least `clear_index_min` · R0, else cloudy.
pub fn solar_regime(
    hour_start_utc: i64,
    forecast_w_m2: f64,
    latitude_deg: f64,
    longitude_deg: f64,
    sun_min_w_m2: f64,
    clear_index_min: f64,
) -> SolarRegime {
    let r0 = clear_sky_w_m2(hour_mean_elevation_deg(hour_start_utc, latitude_deg, longitude_deg));
    if r0 < sun_min_w_m2 {
        SolarRegime::Dark
    } else if forecast_w_m2 >= clear_index_min * r0 {
        SolarRegime::Clear
    } else {
        SolarRegime::Cloudy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::parse_utc;

    /// By hand: on 2017-06-21 in New York (φ = 40.73°, δ = 23.44°, noon
    /// 16:57 UTC) cos z = sin φ sin δ + cos φ cos δ cos H gives 71.8° at
    /// 16:30 (H = 6.75°) and 71.4° at 17:30 (H = 8.25°), so the hour's mean
    /// elevation is 71.6° and R0 = 990 · sin 71.6° − 30 ≈ 909.4 W/m²; local
    /// midnight is dark, so the floor.
    #[test]
    fn clear_sky_normaliser_by_hand() {
        let noon_hour = parse_utc("2017-06-21T16:30:00Z").unwrap();
        let n = clear_sky_normaliser_w_m2(noon_hour, 40.73, -73.98, 50.0);
        assert!((n - 909.4).abs() < 1.0, "{n}");
        let midnight = parse_utc("2017-06-21T04:00:00Z").unwrap();
        assert_eq!(clear_sky_normaliser_w_m2(midnight, 40.73, -73.98, 50.0), 50.0);
        // Low sun: R0 below the floor gives the floor.
        let dawn = parse_utc("2017-12-21T12:00:00Z").unwrap();
        let r0 = clear_sky_w_m2(hour_mean_elevation_deg(dawn, 40.73, -73.98));
        assert!(r0 < 50.0, "{r0}");
        assert_eq!(clear_sky_normaliser_w_m2(dawn, 40.73, -73.98, 50.0), 50.0);
    }

    /// The solstice noon hour of `clear_sky_normaliser_by_hand` (R0 ≈ 909.4
    /// W/m²): a forecast of 0.9 · 909.4 = 818.5 W/m² or more is clear, less is
    /// cloudy; local midnight is dark whatever the forecast says.
    #[test]
    fn solar_regime_by_hand() {
        let noon_hour = parse_utc("2017-06-21T16:30:00Z").unwrap();
        let regime = |f: f64| solar_regime(noon_hour, f, 40.73, -73.98, 50.0, 0.9);
        assert_eq!(regime(900.0), SolarRegime::Clear);
        assert_eq!(regime(820.0), SolarRegime::Clear);
        assert_eq!(regime(817.0), SolarRegime::Cloudy);
        assert_eq!(regime(0.0), SolarRegime::Cloudy);
        let midnight = parse_utc("2017-06-21T04:00:00Z").unwrap();
        assert_eq!(
            solar_regime(midnight, 500.0, 40.73, -73.98, 50.0, 0.9),
            SolarRegime::Dark
        );
        for (i, r) in SolarRegime::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
        }
    }

    // Reference values from the NOAA Solar Calculator (esrl.noaa.gov/gmd/grad/solcalc)
    // for New York (40.73 N, 73.98 W): solar noon on 2017-06-21 is 12:57 EDT
    // (16:57 UTC) with elevation 72.7°; at the winter solstice 2017-12-21
    // noon (16:54 UTC) it is 25.8°.
    #[test]
    fn noon_elevations_match_solar_calculator() {
        let summer = elevation_deg(parse_utc("2017-06-21T16:57:00Z").unwrap(), 40.73, -73.98);
        assert!((summer - 72.7).abs() < 0.15, "summer noon {summer}");
        let winter = elevation_deg(parse_utc("2017-12-21T16:54:00Z").unwrap(), 40.73, -73.98);
        assert!((winter - 25.8).abs() < 0.15, "winter noon {winter}");
        // Upper bound by geometry: 90 − |lat − decl| with decl ≤ 23.44°.
        assert!(summer <= 90.0 - (40.73 - 23.44) + 1e-6);
    }

    #[test]
    fn night_is_dark_and_clouds_dim() {
        let midnight = parse_utc("2017-01-15T05:00:00Z").unwrap(); // 00:00 EST
        assert!(elevation_deg(midnight, 40.73, -73.98) < -30.0);
        assert_eq!(ghi_from_cloud_w_m2(midnight, 0.0, 40.73, -73.98), 0.0);
        assert_eq!(cloud_factor(0.0), 1.0);
        assert!((cloud_factor(8.0) - 0.25).abs() < 1e-15);
        assert!((clear_sky_w_m2(90.0) - 960.0).abs() < 1e-9);
    }
}
