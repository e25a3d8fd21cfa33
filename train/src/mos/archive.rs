//! The post-processed archive: the fitted post-processing applied to every
//! issue, written in the provider archive's format.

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

/// A number as the shortest text that reads back to the same f64 (no
/// negative zero), so the archive holds exactly what the controller computes.
pub(super) fn exact(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

/// The archive as CSV with [`POST_PROCESSED_HEADER`].
pub fn archive_csv(rows: &[ArchiveRow]) -> String {
    let mut s = String::with_capacity(80 * (rows.len() + 1));
    s.push_str(POST_PROCESSED_HEADER);
    s.push('\n');
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{}",
            format_utc(r.issue_time_utc),
            format_utc(r.valid_time_utc),
            exact(r.temp_c),
            exact(r.cloud_okta),
            r.ghi_w_m2.map_or_else(String::new, exact)
        );
    }
    s
}

/// Apply `pp` to the provider archive `provider` for the observations at
/// `observations` and write the result to `out` atomically.
pub fn write_post_processed_archive(
    pp: &PostProcessing,
    location: (f64, f64),
    observations: &Path,
    provider: &Path,
    out: &Path,
) -> Result<(), MosError> {
    let rows = read_observations_csv(observations)?;
    let archive = read_forecast_archive(provider)?;
    let issues = issues(&rows, &archive, location, pp.horizon());
    let text = archive_csv(&post_processed_rows(pp, &issues, location));
    write_file_atomic(out, text.as_bytes()).map_err(|source| MosError::Write {
        path: out.to_path_buf(),
        source,
    })
}
