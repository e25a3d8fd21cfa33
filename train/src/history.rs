//! Rolling fits (ARCHITECTURE §3.6): which past hours a fit made at time
//! `until` may learn from, given a history rule.
//!
//! A decision hour t is usable at `until` when its whole horizon has been
//! observed: the observations of t..t+H−1 (temperature read at the hour,
//! irradiance the mean over the hour) exist once t + H ≤ until, so the
//! spans end (exclusive) at until − (H−1) h. A rule is a recent window
//! (`--window 60d`, or `all`: from the start of the site's training season),
//! optionally with the same calendar weeks of earlier years (`--prior-years
//! 1 --prior-window 60d`: a window of that length centred on the same date
//! one year, two years, … earlier). Spans are then clipped to the hours the
//! weather files really hold: an hour inside a long import gap (filled over
//! more than the importer's limit) is not an observation, and no decision
//! hour whose horizon touches one is kept.

use std::fmt;

use ddrmpc_online::time::{format_utc, HOUR_S};
use thiserror::Error;

use crate::formats::{ForecastArchive, ObservationRow};
use crate::import::LongGap;
use crate::samples::{error_samples, ErrorSamples, SamplesError};
use crate::site::{Season, Site};

const DAY_S: i64 = 86_400;
/// A year back, in days (the same calendar weeks drift by a day in leap years).
const YEAR_DAYS: i64 = 365;

/// Which past hours a rolling fit trains on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HistoryRule {
    /// The recent window: `Some(days)` before `until`, or `None`: every hour
    /// from the start of the site's training season.
    pub recent_days: Option<u32>,
    /// How many earlier years contribute their same calendar weeks.
    pub prior_years: u32,
    /// Length of each earlier year's window, centred on the same date [days].
    pub prior_days: u32,
}

#[derive(Debug, Error, PartialEq)]
pub enum HistoryError {
    #[error("--window {0:?}: expected a number of days such as `60d`, or `all`")]
    BadWindow(String),
    #[error("--window must be at least 1 day")]
    ZeroWindow,
    #[error("--prior-years {years} needs --prior-window of at least 1 day")]
    ZeroPriorWindow { years: u32 },
    #[error(
        "history {rule} up to {until}: no decision hour has its whole horizon observed \
         (spans {spans}); the weather files hold no data there"
    )]
    NoHours { rule: String, until: String, spans: String },
}

/// Parse a window: `60d` (days) or `all`.
pub fn parse_window(text: &str) -> Result<Option<u32>, HistoryError> {
    let t = text.trim();
    if t == "all" {
        return Ok(None);
    }
    let days: u32 = t
        .strip_suffix('d')
        .and_then(|d| d.parse().ok())
        .ok_or_else(|| HistoryError::BadWindow(text.to_string()))?;
    if days == 0 {
        return Err(HistoryError::ZeroWindow);
    }
    Ok(Some(days))
}

impl HistoryRule {
    pub fn new(recent_days: Option<u32>, prior_years: u32, prior_days: u32) -> Result<Self, HistoryError> {
        if recent_days == Some(0) {
            return Err(HistoryError::ZeroWindow);
        }
        if prior_years > 0 && prior_days == 0 {
            return Err(HistoryError::ZeroPriorWindow { years: prior_years });
        }
        Ok(HistoryRule {
            recent_days,
            prior_years,
            prior_days,
        })
    }

    /// The spans of decision hours usable at `until` (sorted, disjoint),
    /// before clipping to the data. `season_start_utc`: where `all` begins.
    pub fn spans(&self, until_utc: i64, horizon: usize, season_start_utc: i64) -> Vec<Season> {
        let end = until_utc - (horizon as i64 - 1) * HOUR_S;
        let mut spans = Vec::new();
        let start = match self.recent_days {
            Some(d) => until_utc - d as i64 * DAY_S,
            None => season_start_utc,
        };
        if start < end {
            spans.push(Season {
                start_utc: start,
                end_utc: end,
            });
        }
        let half = self.prior_days as i64 * DAY_S / 2;
        for y in 1..=self.prior_years as i64 {
            let centre = until_utc - y * YEAR_DAYS * DAY_S;
            let s = Season {
                start_utc: centre - half,
                end_utc: (centre + half).min(end),
            };
            if s.start_utc < s.end_utc {
                spans.push(s);
            }
        }
        Season::merge(spans)
    }
}

impl fmt::Display for HistoryRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.recent_days {
            Some(d) => write!(f, "recent {d} d")?,
            None => write!(f, "all since the training season")?,
        }
        if self.prior_years > 0 {
            write!(
                f,
                " + {} d around the same date in each of {} earlier year{}",
                self.prior_days,
                self.prior_years,
                if self.prior_years == 1 { "" } else { "s" }
            )?;
        }
        Ok(())
    }
}

/// `spans` without the decision hours whose horizon touches a long gap.
pub fn without_gaps(spans: &[Season], gaps: &[LongGap], horizon: usize) -> Vec<Season> {
    let mut out = spans.to_vec();
    for g in gaps {
        // t..t+H−1 meets [start, end) when t ∈ [start − (H−1) h, end).
        let cut = Season {
            start_utc: g.start_utc - (horizon as i64 - 1) * HOUR_S,
            end_utc: g.end_utc,
        };
        out = out
            .into_iter()
            .flat_map(|s| {
                let mut pieces = Vec::with_capacity(2);
                if s.start_utc < cut.start_utc.min(s.end_utc) {
                    pieces.push(Season {
                        start_utc: s.start_utc,
                        end_utc: cut.start_utc.min(s.end_utc),
                    });
                }
                if cut.end_utc.max(s.start_utc) < s.end_utc {
                    pieces.push(Season {
                        start_utc: cut.end_utc.max(s.start_utc),
                        end_utc: s.end_utc,
                    });
                }
                pieces
            })
            .collect();
    }
    out
}

/// The spans as text for reports and provenance.
pub fn spans_text(spans: &[Season]) -> String {
    if spans.is_empty() {
        return "none".into();
    }
    spans
        .iter()
        .map(|s| format!("{} .. {}", format_utc(s.start_utc), format_utc(s.end_utc)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The spans a rolling artifact recorded (`train_spans_utc` in its
/// provenance), or `None` for a fit on the site file's training season.
pub fn recorded_spans(artifact: &ddrmpc_online::artifact::Artifact) -> Option<Vec<Season>> {
    let text = artifact
        .provenance
        .settings
        .iter()
        .find(|(k, _)| k == "train_spans_utc")
        .map(|(_, v)| v)?;
    text.split(", ")
        .map(|span| {
            let (a, b) = span.split_once(" .. ")?;
            Some(Season {
                start_utc: ddrmpc_online::time::parse_utc(a).ok()?,
                end_utc: ddrmpc_online::time::parse_utc(b).ok()?,
            })
        })
        .collect()
}

/// The rolling site at `until`: spans of `rule`, clipped to the long gaps
/// of the import, refused when nothing is left.
pub fn rolling_site(
    site: &Site,
    rule: &HistoryRule,
    until_utc: i64,
    horizon: usize,
    gaps: &[LongGap],
) -> Result<Site, HistoryError> {
    let spans = rule.spans(until_utc, horizon, site.train.start_utc);
    let kept = without_gaps(&spans, gaps, horizon);
    if kept.is_empty() {
        return Err(HistoryError::NoHours {
            rule: rule.to_string(),
            until: format_utc(until_utc),
            spans: spans_text(&spans),
        });
    }
    Ok(site.with_train_spans(kept))
}

/// The error samples of the decision hours in `site.train_spans` (the
/// samples over the spans' hull, then filtered).
pub fn training_samples(
    observations: &[ObservationRow],
    forecasts: &ForecastArchive,
    site: &Site,
    horizon: usize,
) -> Result<ErrorSamples, SamplesError> {
    let all = error_samples(observations, forecasts, site, &site.train, horizon)?;
    if site.train_spans.len() == 1 && site.train_spans[0] == site.train {
        return Ok(all);
    }
    Ok(all.retain_hours(|t| site.train_spans.iter().any(|s| s.contains(t))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::import::Variable;

    const T: i64 = 1_518_584_400; // 2018-02-14T05:00:00Z

    #[test]
    fn windows_parse_and_refuse() {
        assert_eq!(parse_window("60d"), Ok(Some(60)));
        assert_eq!(parse_window("all"), Ok(None));
        assert!(matches!(parse_window("60"), Err(HistoryError::BadWindow(_))));
        assert_eq!(parse_window("0d"), Err(HistoryError::ZeroWindow));
        assert!(HistoryRule::new(Some(30), 1, 0).is_err());
    }

    #[test]
    fn recent_window_ends_where_the_horizon_is_observed() {
        let rule = HistoryRule::new(Some(60), 0, 0).unwrap();
        let s = rule.spans(T, 5, 0);
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].start_utc, T - 60 * DAY_S);
        // Last usable decision hour: T − 5 h (its hours T−5h..T−1h are observed by T).
        assert!(s[0].contains(T - 5 * HOUR_S));
        assert!(!s[0].contains(T - 4 * HOUR_S));
    }

    #[test]
    fn prior_years_add_centred_windows_and_merge() {
        let rule = HistoryRule::new(Some(30), 2, 60).unwrap();
        let s = rule.spans(T, 5, 0);
        assert_eq!(s.len(), 3);
        assert_eq!(s[0].start_utc, T - 2 * 365 * DAY_S - 30 * DAY_S);
        assert_eq!(s[1].end_utc, T - 365 * DAY_S + 30 * DAY_S);
        assert_eq!(s[2].start_utc, T - 30 * DAY_S);
        // A prior window wider than a year overlaps the recent one: merged.
        let wide = HistoryRule::new(Some(30), 1, 800).unwrap().spans(T, 5, 0);
        assert_eq!(wide.len(), 1);
        assert_eq!(wide[0].end_utc, T - 4 * HOUR_S);
    }

    #[test]
    fn gaps_cut_every_hour_whose_horizon_meets_them() {
        let span = [Season {
            start_utc: 0,
            end_utc: 100 * HOUR_S,
        }];
        let gap = LongGap {
            variable: Variable::Temperature,
            start_utc: 40 * HOUR_S,
            end_utc: 60 * HOUR_S,
            hours: 20,
        };
        let kept = without_gaps(&span, &[gap], 5);
        assert_eq!(
            kept,
            vec![
                Season {
                    start_utc: 0,
                    end_utc: 36 * HOUR_S
                },
                Season {
                    start_utc: 60 * HOUR_S,
                    end_utc: 100 * HOUR_S
                }
            ]
        );
        // Hour 35's horizon 35..39 stays clear of the gap; hour 36's reaches 40.
        assert!(kept[0].contains(35 * HOUR_S) && !kept[0].contains(36 * HOUR_S));
    }
}
