//! The forecast archive as the error samples take it: the hours checked,
//! and for each decision hour the latest issue at or before it.

use std::path::Path;

use super::*;

/// Refuse times off the hour; `times[i]` sits on line `lines[i]`.
pub(super) fn check_hours(path: &Path, column: &str, times: &[i64], lines: &[usize]) -> Result<(), SamplesError> {
    match times.iter().position(|t| t.rem_euclid(HOUR_S) != 0) {
        Some(i) => Err(FormatError::Row {
            path: path.to_path_buf(),
            line: lines[i],
            reason: format!("{column} {} is not on the hour", format_utc(times[i])),
        }
        .into()),
        None => Ok(()),
    }
}

/// Refuse forecast rows off the hour or repeating an (issue, valid) pair (the
/// as-of join would pick one of them arbitrarily); valid before issue the
/// reader refuses. Returns the row indices in (issue, valid) order.
pub(super) fn sorted_forecast_keys(archive: &ForecastArchive) -> Result<Vec<usize>, SamplesError> {
    let path = archive.path();
    let issue: Vec<i64> = archive.rows.iter().map(|r| r.issue_time_utc).collect();
    let valid: Vec<i64> = archive.rows.iter().map(|r| r.valid_time_utc).collect();
    check_hours(path, "issue_time_utc", &issue, &archive.lines)?;
    check_hours(path, "valid_time_utc", &valid, &archive.lines)?;
    let mut order: Vec<usize> = (0..issue.len()).collect();
    order.sort_unstable_by_key(|&i| (issue[i], valid[i], i));
    for pair in order.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if (issue[a], valid[a]) == (issue[b], valid[b]) {
            return Err(FormatError::Row {
                path: path.to_path_buf(),
                line: archive.lines[b],
                reason: format!(
                    "repeats the forecast issued {} for {} (also on line {})",
                    format_utc(issue[a]),
                    format_utc(valid[a]),
                    archive.lines[a]
                ),
            }
            .into());
        }
    }
    Ok(order)
}

/// For every (decision hour t, valid hour v) of the grid, the archive row of
/// the latest issue ≤ t among the rows valid at v: a backward as-of join on
/// issue time by valid time. `order` sorts the archive by (issue, valid), so
/// each valid hour's rows are in issue order, and the grid is in t order.
pub(super) fn latest_issue_rows(
    path: &Path,
    archive: &[ArchiveRow],
    order: &[usize],
    grid_t: Vec<i64>,
    grid_v: Vec<i64>,
) -> Result<Vec<Option<usize>>, SamplesError> {
    let polars_err = |source| SamplesError::Polars {
        path: path.to_path_buf(),
        source,
    };
    let n = grid_t.len();
    let grid = DataFrame::new(
        n,
        vec![Column::new("t".into(), grid_t), Column::new("v".into(), grid_v)],
    )
    .map_err(polars_err)?;
    let right = DataFrame::new(
        order.len(),
        vec![
            Column::new(
                "issue".into(),
                order.iter().map(|&i| archive[i].issue_time_utc).collect::<Vec<i64>>(),
            ),
            Column::new(
                "valid".into(),
                order.iter().map(|&i| archive[i].valid_time_utc).collect::<Vec<i64>>(),
            ),
            Column::new("row".into(), order.iter().map(|&i| i as i64).collect::<Vec<i64>>()),
        ],
    )
    .map_err(polars_err)?;
    let joined = grid
        .join_asof_by(
            &right,
            "t",
            "issue",
            ["v"],
            ["valid"],
            AsofStrategy::Backward,
            None,
            true,
            false,
        )
        .map_err(polars_err)?;
    let rows: Vec<Option<usize>> = joined
        .column("row")
        .map_err(polars_err)?
        .i64()
        .map_err(polars_err)?
        .iter()
        .map(|r| r.map(|r| r as usize))
        .collect();
    if rows.len() != n {
        return Err(polars_err(PolarsError::ComputeError(
            format!("gave {} rows for {n} (decision hour, lead) pairs", rows.len()).into(),
        )));
    }
    Ok(rows)
}
