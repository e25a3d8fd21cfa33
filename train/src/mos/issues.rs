//! The training season's decision hours as the post-processing sees them,
//! and the hours held out of its fit (every calibration hour of either
//! design and its ±H window).

use super::*;
use crate::calibrate::CalibrationDesign;

/// One decision hour as the post-processing sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Issue {
    pub time_utc: i64,
    pub provider_temp_c: Vec<f64>,
    pub provider_cloud_okta: Vec<f64>,
    pub provider_ghi_w_m2: Vec<f64>,
    /// Observation of hour t − 1.
    pub measured: Measured,
    /// Observed temperature and GHI of t..t+H−1, when all are observed.
    pub truth: Option<(Vec<f64>, Vec<f64>)>,
}

/// Every hour t of `observations` for which the archive has a forecast of
/// each lead issued at or before t (the latest such, per valid hour: the
/// as-of rule of the error samples), with the measurement of t − 1.
pub fn issues(
    observations: &[ObservationRow],
    archive: &[ArchiveRow],
    location: (f64, f64),
    horizon: usize,
) -> Vec<Issue> {
    let obs: HashMap<i64, &ObservationRow> = observations.iter().map(|r| (r.time_utc, r)).collect();
    let mut by_valid: HashMap<i64, Vec<&ArchiveRow>> = HashMap::new();
    for r in archive {
        by_valid.entry(r.valid_time_utc).or_default().push(r);
    }
    for rows in by_valid.values_mut() {
        rows.sort_by_key(|r| r.issue_time_utc);
    }
    let as_of = |valid: i64, t: i64| -> Option<&ArchiveRow> {
        let rows = by_valid.get(&valid)?;
        let at = rows.partition_point(|r| r.issue_time_utc <= t);
        at.checked_sub(1).map(|i| rows[i])
    };
    let mut out = Vec::with_capacity(observations.len());
    'hours: for o in observations {
        let t = o.time_utc;
        let mut issue = Issue {
            time_utc: t,
            provider_temp_c: Vec::with_capacity(horizon),
            provider_cloud_okta: Vec::with_capacity(horizon),
            provider_ghi_w_m2: Vec::with_capacity(horizon),
            measured: obs.get(&(t - HOUR_S)).map_or_else(Measured::default, |p| Measured {
                temp_c: Some(p.temp_c),
                ghi_w_m2: Some(p.ghi_w_m2),
            }),
            truth: None,
        };
        let (mut temp, mut ghi) = (Vec::with_capacity(horizon), Vec::with_capacity(horizon));
        for k in 0..horizon {
            let valid = t + k as i64 * HOUR_S;
            let Some(row) = as_of(valid, t) else {
                continue 'hours;
            };
            issue.provider_temp_c.push(row.temp_c);
            issue.provider_cloud_okta.push(row.cloud_okta);
            issue.provider_ghi_w_m2.push(
                row.ghi_w_m2
                    .unwrap_or_else(|| ghi_from_cloud_w_m2(valid, row.cloud_okta, location.0, location.1)),
            );
            if let Some(v) = obs.get(&valid) {
                temp.push(v.temp_c);
                ghi.push(v.ghi_w_m2);
            }
        }
        if temp.len() == horizon {
            issue.truth = Some((temp, ghi));
        }
        out.push(issue);
    }
    out
}

/// The calibration hours of both calibration designs on the training
/// season's decision hours, sorted: what the post-processing never sees.
pub fn held_out_hours(train_hours_utc: &[i64], options: &MosOptions) -> Result<Vec<i64>, CalibrationError> {
    let mut out = Vec::new();
    for design in [CalibrationDesign::Fixed(options.n_calib), CalibrationDesign::Daily] {
        let split = calibrate::split(
            train_hours_utc,
            design,
            options.horizon,
            options.max_train,
            options.seed,
        )?;
        out.extend(split.calib.iter().map(|&i| train_hours_utc[i]));
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Whether issue `t` is within H hours of a held-out hour (sorted).
pub(super) fn near_held_out(t: i64, held_out: &[i64], horizon: usize) -> bool {
    let h = horizon as i64 * HOUR_S;
    let p = held_out.partition_point(|&c| c < t);
    (p < held_out.len() && held_out[p] - t <= h) || (p > 0 && t - held_out[p - 1] <= h)
}
