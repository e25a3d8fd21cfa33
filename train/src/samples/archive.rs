//! The forecast archive as the error samples read it: every row with its
//! file line, the hours checked, and for each decision hour the latest issue
//! at or before it.

use super::*;

/// Columns the archive must have here: `cloud_okta` too, since forecast solar
/// comes from it when the archive has no `ghi_w_m2`.
pub(super) const ARCHIVE_COLUMNS: [&str; 4] = ["issue_time_utc", "valid_time_utc", "temp_c", "cloud_okta"];

/// The forecast archive's rows, the file line of each, and whether it has a
/// `ghi_w_m2` column (then every row has a value there).
pub(super) struct Archive {
    pub(super) rows: Vec<ArchiveRow>,
    pub(super) lines: Vec<usize>,
    pub(super) has_ghi: bool,
}

pub(super) fn read_archive(path: &Path) -> Result<Archive, SamplesError> {
    let text = std::fs::read_to_string(path).map_err(|source| SamplesError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines();
    // The header as the archive reader splits it.
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    for column in ARCHIVE_COLUMNS {
        if !header.contains(&column) {
            return Err(SamplesError::MissingColumn {
                path: path.to_path_buf(),
                column,
                found: header.iter().map(|h| h.to_string()).collect(),
            });
        }
    }
    let ghi_col = header.iter().position(|h| *h == "ghi_w_m2");
    let rows = parse_forecast_archive(path, &text)?;
    // The reader skips blank lines; row i comes from the i-th other line.
    let body: Vec<(usize, &str)> = lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 2, l))
        .collect();
    debug_assert_eq!(body.len(), rows.len());
    if let Some(c) = ghi_col {
        // The reader takes an empty `ghi_w_m2` for "use the cloud cover"; the
        // samples take the column for the forecast solar and refuse a hole in it.
        if let Some(i) = rows.iter().position(|r| r.ghi_w_m2.is_none()) {
            let (line, raw) = body[i];
            let text = raw.split(',').nth(c).unwrap_or("").trim();
            return Err(SamplesError::BadValue {
                path: path.to_path_buf(),
                line,
                column: "ghi_w_m2",
                reason: format!("{text:?} is not a finite number"),
            });
        }
    }
    Ok(Archive {
        rows,
        lines: body.into_iter().map(|(line, _)| line).collect(),
        has_ghi: ghi_col.is_some(),
    })
}

/// Refuse times off the hour; `times[i]` sits on line `lines[i]`.
pub(super) fn check_hours(path: &Path, column: &str, times: &[i64], lines: &[usize]) -> Result<(), SamplesError> {
    match times.iter().position(|t| t.rem_euclid(HOUR_S) != 0) {
        Some(i) => Err(SamplesError::BadRow {
            path: path.to_path_buf(),
            line: lines[i],
            reason: format!("{column} {} is not on the hour", format_utc(times[i])),
        }),
        None => Ok(()),
    }
}

/// Refuse forecast rows off the hour or repeating an (issue, valid) pair (the
/// as-of join would pick one of them arbitrarily); valid before issue the
/// reader refuses. Returns the row indices in (issue, valid) order.
pub(super) fn sorted_forecast_keys(path: &Path, archive: &Archive) -> Result<Vec<usize>, SamplesError> {
    let issue: Vec<i64> = archive.rows.iter().map(|r| r.issue_time_utc).collect();
    let valid: Vec<i64> = archive.rows.iter().map(|r| r.valid_time_utc).collect();
    check_hours(path, "issue_time_utc", &issue, &archive.lines)?;
    check_hours(path, "valid_time_utc", &valid, &archive.lines)?;
    let mut order: Vec<usize> = (0..issue.len()).collect();
    order.sort_unstable_by_key(|&i| (issue[i], valid[i], i));
    for pair in order.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if (issue[a], valid[a]) == (issue[b], valid[b]) {
            return Err(SamplesError::BadRow {
                path: path.to_path_buf(),
                line: archive.lines[b],
                reason: format!(
                    "repeats the forecast issued {} for {} (also on line {})",
                    format_utc(issue[a]),
                    format_utc(valid[a]),
                    archive.lines[a]
                ),
            });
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
