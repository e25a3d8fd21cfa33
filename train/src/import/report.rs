//! What an import did: the files read, filled hours, long gaps and refused
//! values, for people (`Display`) and, as JSON, for tools.

use std::fmt;
use std::path::PathBuf;

use ddrmpc_online::time::format_utc;
use serde::Serialize;

use super::{RefusedValue, Variable};

/// A run of consecutive filled hours longer than the variable's limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LongGap {
    pub variable: Variable,
    /// First filled hour.
    #[serde(serialize_with = "ser_utc")]
    pub start_utc: i64,
    /// Hour after the last filled one.
    #[serde(serialize_with = "ser_utc")]
    pub end_utc: i64,
    pub hours: usize,
}

impl fmt::Display for LongGap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} h from {} to {}",
            self.variable,
            self.hours,
            format_utc(self.start_utc),
            format_utc(self.end_utc)
        )
    }
}

fn ser_utc<S: serde::Serializer>(t: &i64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format_utc(*t))
}

/// Filled hours per variable.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FilledHours {
    pub temp: usize,
    pub cloud: usize,
    pub ghi: usize,
}

/// One input file and what was read from it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileSummary {
    pub path: PathBuf,
    pub lines: usize,
    pub readings: usize,
}

/// What an import did, for people and (as JSON) for tools.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImportReport {
    pub site: String,
    pub seasons: Vec<SeasonSummary>,
    /// Rows written (hours over all seasons).
    pub hours: usize,
    pub files: Vec<FileSummary>,
    /// Values kept after stripping a flag suffix, plus ISD-Lite sky cover 9/10 read as 8.
    pub repaired_flagged_values: usize,
    pub filled_hours: FilledHours,
    pub long_gaps: Vec<LongGap>,
    pub duplicates_dropped: usize,
    /// Whether some input was out of time order and had to be sorted.
    pub input_sorted: bool,
    pub lines_refused: usize,
    pub refused_values: Vec<RefusedValue>,
    /// Hours of an irradiance site whose solar came from the cloud formula
    /// because the irradiance file had no value (e.g. NSRDB's missing Feb 29).
    pub ghi_from_cloud_hours: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SeasonSummary {
    #[serde(serialize_with = "ser_utc")]
    pub start_utc: i64,
    #[serde(serialize_with = "ser_utc")]
    pub end_utc: i64,
    pub hours: usize,
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "site {}: {} hourly rows", self.site, self.hours)?;
        for s in &self.seasons {
            writeln!(
                f,
                "  season {} .. {} ({} h)",
                format_utc(s.start_utc),
                format_utc(s.end_utc),
                s.hours
            )?;
        }
        for file in &self.files {
            writeln!(
                f,
                "  read {}: {} lines, {} readings",
                file.path.display(),
                file.lines,
                file.readings
            )?;
        }
        let fh = self.filled_hours;
        writeln!(
            f,
            "  filled hours: temperature {}, cloud {}, ghi {} ({} ghi hours from the cloud formula)",
            fh.temp, fh.cloud, fh.ghi, self.ghi_from_cloud_hours
        )?;
        writeln!(
            f,
            "  repaired values (flag suffix stripped, or ISD-Lite sky 9/10 read as 8) {}, \
             duplicates dropped {}, input sorted: {}",
            self.repaired_flagged_values,
            self.duplicates_dropped,
            if self.input_sorted {
                "yes"
            } else {
                "no (already in order)"
            }
        )?;
        writeln!(f, "  values refused (treated as missing): {}", self.lines_refused)?;
        for r in &self.refused_values {
            writeln!(
                f,
                "    {}: line {}: field `{}` = {:?}: {}",
                r.file.display(),
                r.line,
                r.field,
                r.value,
                r.reason
            )?;
        }
        writeln!(f, "  long gaps: {}", self.long_gaps.len())?;
        for g in &self.long_gaps {
            writeln!(f, "    {g}")?;
        }
        Ok(())
    }
}
