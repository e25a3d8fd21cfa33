//! The post-processing's solar combination (ARCHITECTURE §3.5,
//! `online/src/mos.rs`) redone by hand for one daytime and one dawn
//! decision hour in New York: the clear-sky index of the previous hour
//! κ = G(t−1) / max(R0(t−1), floor) clipped to [0, 1.5], smart persistence
//! κ·R0(t + k) when hour t − 1 was sunlit (R0(t−1) ≥ floor), the provider's
//! forecast when it was not, and the sum clipped at 0. The clear-sky
//! irradiance R0 itself is `clear_sky_of_hour` (checked against
//! Kasten–Czeplak in its own tests); what is checked here is how the
//! features are chosen and combined.

use ddrmpc_online::encoding::fixture::example_post_processing;
use ddrmpc_online::mos::{clear_sky_of_hour, Measured, PostProcessing, SolarFeature, MAX_CLEAR_SKY_INDEX};
use ddrmpc_online::time::parse_utc;

const NYC: (f64, f64) = (40.73, -73.98);
const FLOOR: f64 = 50.0;

fn model(coef: Vec<Vec<f64>>) -> PostProcessing {
    let mut pp = example_post_processing(coef.len());
    pp.solar_features = vec![
        SolarFeature::SmartPersistence,
        SolarFeature::ProviderIfDarkBefore,
        SolarFeature::ClearSky,
    ];
    pp.solar_coef = coef;
    pp.floor_w_m2 = FLOOR;
    pp
}

/// The post-processed irradiance of `provider` at decision hour `t` with
/// G(t−1) = `ghi_before`.
fn apply(pp: &PostProcessing, t: i64, ghi_before: f64, provider: &[f64]) -> Vec<f64> {
    let mut temp = vec![0.0; provider.len()];
    let mut ghi = provider.to_vec();
    let applied = pp.apply(
        t,
        NYC,
        Measured {
            temp_c: None,
            ghi_w_m2: Some(ghi_before),
        },
        &mut temp,
        &mut ghi,
    );
    assert!(applied.solar && !applied.temp);
    ghi
}

fn r0(t: i64) -> f64 {
    clear_sky_of_hour(t, NYC.0, NYC.1)
}

#[test]
fn noon_uses_smart_persistence_and_clips_the_index() {
    // 2018-01-10T17:00Z is noon EST: the hour before (11:00–12:00) is sunlit.
    let t = parse_utc("2018-01-10T17:00:00Z").unwrap();
    let before = r0(t - 3600);
    assert!(before > 300.0, "R0(t−1) = {before}");
    let coef = vec![vec![0.9, 5.0, 0.05], vec![0.8, 5.0, 0.1], vec![0.7, 5.0, -2.0]];
    let pp = model(coef.clone());
    let provider = [123.0, 234.0, 345.0];
    for (g, kappa) in [(0.5 * before, 0.5), (10.0 * before, MAX_CLEAR_SKY_INDEX), (0.0, 0.0)] {
        let got = apply(&pp, t, g, &provider);
        for k in 0..3 {
            let r = r0(t + 3600 * k as i64);
            // The provider term is off (the hour before was sunlit); lead 3's
            // clear-sky coefficient drives the sum below 0: clipped.
            let hand = (coef[k][0] * kappa * r + coef[k][2] * r).max(0.0);
            assert!(
                (got[k] - hand).abs() <= 1e-9 * hand.max(1.0),
                "G = {g}, lead {k}: {} by hand {hand}",
                got[k]
            );
        }
        assert_eq!(got[2], 0.0, "G = {g}: a negative combination is clipped at 0");
    }
}

#[test]
fn dawn_uses_the_provider() {
    // 2018-01-10T12:00Z is 07:00 EST: the hour before is dark (R0 below
    // the floor), the valid hours 07:00–10:00 rise into daylight.
    let t = parse_utc("2018-01-10T12:00:00Z").unwrap();
    assert!(r0(t - 3600) < FLOOR, "R0(t−1) = {}", r0(t - 3600));
    let coef = vec![vec![9.0, 0.6, 0.1], vec![9.0, 0.7, 0.2], vec![9.0, 0.8, 0.3]];
    let pp = model(coef.clone());
    let provider = [10.0, 150.0, 300.0];
    // Whatever the pyranometer read in the dark hour, smart persistence is off.
    for g in [0.0, 30.0] {
        let got = apply(&pp, t, g, &provider);
        for k in 0..3 {
            let hand = coef[k][1] * provider[k] + coef[k][2] * r0(t + 3600 * k as i64);
            assert!(
                (got[k] - hand).abs() <= 1e-9 * hand.max(1.0),
                "G = {g}, lead {k}: {} by hand {hand}",
                got[k]
            );
        }
    }
    // A negative provider forecast counts as 0 (solar forecasts are clipped).
    let got = apply(&pp, t, 0.0, &[-40.0, 150.0, 300.0]);
    let hand = coef[0][2] * r0(t);
    assert!(
        (got[0] - hand).abs() <= 1e-9 * hand.max(1.0),
        "{} by hand {hand}",
        got[0]
    );
}
