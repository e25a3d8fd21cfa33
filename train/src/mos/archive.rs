//! The post-processed archive: the fitted post-processing applied to every
//! issue, in the provider archive's format.

use super::*;

/// `pp` applied to every issue: the post-processed archive's rows (issue t,
/// valid t + k; the provider's cloud cover kept for reference).
pub fn post_processed_rows(pp: &PostProcessing, issues: &[Issue], location: (f64, f64)) -> Vec<ArchiveRow> {
    let mut out = Vec::with_capacity(issues.len() * pp.horizon());
    for issue in issues {
        let mut temp = issue.provider_temp_c.clone();
        let mut ghi = issue.provider_ghi_w_m2.clone();
        pp.apply(issue.time_utc, location, issue.measured, &mut temp, &mut ghi);
        for k in 0..temp.len() {
            out.push(ArchiveRow {
                issue_time_utc: issue.time_utc,
                valid_time_utc: issue.time_utc + k as i64 * HOUR_S,
                temp_c: temp[k],
                cloud_okta: issue.provider_cloud_okta[k],
                ghi_w_m2: Some(ghi[k]),
            });
        }
    }
    out
}

/// `pp` applied to the provider's archive for the observations: the
/// post-processed archive's bytes.
pub fn post_processed_archive(
    pp: &PostProcessing,
    location: (f64, f64),
    observations: &[ObservationRow],
    provider: &[ArchiveRow],
) -> Vec<u8> {
    let issues = issues(observations, provider, location, pp.horizon());
    crate::formats::archive::archive_csv(
        &post_processed_rows(pp, &issues, location),
        crate::formats::archive::Numbers::Exact,
    )
}
