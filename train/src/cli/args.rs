//! Argument groups more than one command takes (`#[command(flatten)]`): where
//! a site's data come from, the history rule of a rolling or nightly fit, and
//! the evaluation's plant. Each group parses to the library's own types.

use std::num::NonZeroUsize;
use std::path::PathBuf;

use crate::cli::UsageError;
use crate::history::{parse_window, HistoryRule};
use crate::pipeline::SiteFiles;

/// Where a command's site data come from (`fit`, `retrain`, `simulate`, `audit`).
#[derive(Debug, Clone, clap::Args)]
pub struct SiteData {
    /// Site file (`data/sites/*.toml`).
    #[arg(long)]
    pub site: PathBuf,
    /// Observation CSV (skips the import; needs --forecasts too).
    #[arg(long, requires = "forecasts")]
    pub observations: Option<PathBuf>,
    /// The provider's forecast archive CSV (skips the baseline forecaster;
    /// needs --observations too); an artifact's post-processing is applied to it.
    #[arg(long, requires = "observations")]
    pub forecasts: Option<PathBuf>,
    /// Directory for the imported observations and forecasts
    /// [default: <system temp dir>/ddrmpc-train-data/<site file stem>].
    #[arg(long)]
    pub work: Option<PathBuf>,
}

impl SiteData {
    pub fn files(&self) -> SiteFiles {
        SiteFiles {
            site: self.site.clone(),
            observations: self.observations.clone(),
            forecasts: self.forecasts.clone(),
            work: self.work.clone(),
        }
    }
}

/// The history a rolling fit (`fit --until`, `retrain`) or a nightly
/// retraining (`run --retrain nightly`) learns from (ARCHITECTURE §8.3).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct HistoryArgs {
    /// The recent window before the fit time (`60d`), or `all` (every hour
    /// from the start of the site file's training season) [default: 60d].
    #[arg(long)]
    pub window: Option<String>,
    /// Also the same calendar weeks of this many earlier years [default: 0].
    #[arg(long)]
    pub prior_years: Option<u32>,
    /// Length of each earlier year's window, centred on the same date
    /// (needs --prior-years) [default: 60d].
    #[arg(long)]
    pub prior_window: Option<String>,
}

impl HistoryArgs {
    /// The first of these flags given on the command line, if any.
    pub fn given(&self) -> Option<&'static str> {
        if self.window.is_some() {
            Some("--window")
        } else if self.prior_years.is_some() {
            Some("--prior-years")
        } else {
            self.prior_window.as_ref().map(|_| "--prior-window")
        }
    }

    /// The rule these flags (and their defaults) say.
    pub fn rule(&self) -> anyhow::Result<HistoryRule> {
        let recent = parse_window(self.window.as_deref().unwrap_or("60d"))?;
        let years = self.prior_years.unwrap_or(0);
        let prior = match (years, &self.prior_window) {
            (0, Some(_)) => return Err(UsageError("--prior-window needs --prior-years (at least 1)".into()).into()),
            (0, None) => 0,
            (_, w) => parse_window(w.as_deref().unwrap_or("60d"))?
                .ok_or_else(|| anyhow::anyhow!("--prior-window must be a number of days such as `60d`"))?,
        };
        Ok(HistoryRule::new(recent, years, prior)?)
    }
}

/// The plant of a closed-loop evaluation (`simulate`, `run`).
#[derive(Debug, Clone, clap::Args)]
pub struct PlantArgs {
    /// The paper's plant: no vents.
    #[arg(long)]
    pub no_ventilation: bool,
    /// The paper's literal sets, without w_sol ≥ −v̂_sol (ARCHITECTURE §4.4).
    #[arg(long)]
    pub no_physical_bounds: bool,
    /// Plant with n nodes per layer (the controllers keep the 4-node model).
    #[arg(long)]
    pub plant_nodes_per_layer: Option<NonZeroUsize>,
    /// The plant's sub-step in seconds, dividing the hour (3600: the hourly plant).
    #[arg(long, default_value_t = crate::simulate::DEFAULT_SUBSTEP_S)]
    pub substep_s: f64,
    /// Tune the climate computer's loop (LOOP) on the first N days of the
    /// training season only [default: the whole training season].
    #[arg(long)]
    pub loop_tuning_days: Option<NonZeroUsize>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn history(window: Option<&str>, years: Option<u32>, prior: Option<&str>) -> HistoryArgs {
        HistoryArgs {
            window: window.map(str::to_string),
            prior_years: years,
            prior_window: prior.map(str::to_string),
        }
    }

    #[test]
    fn the_history_flags_parse_to_the_rule_they_say() {
        let none = history(None, None, None);
        assert_eq!(none.given(), None);
        assert_eq!(none.rule().unwrap(), HistoryRule::new(Some(60), 0, 0).unwrap());
        let all = history(Some("all"), None, None);
        assert_eq!(all.given(), Some("--window"));
        assert_eq!(all.rule().unwrap(), HistoryRule::new(None, 0, 0).unwrap());
        let prior = history(None, Some(1), None);
        assert_eq!(prior.given(), Some("--prior-years"));
        assert_eq!(prior.rule().unwrap(), HistoryRule::new(Some(60), 1, 60).unwrap());
        let both = history(Some("30d"), Some(2), Some("14d"));
        assert_eq!(both.rule().unwrap(), HistoryRule::new(Some(30), 2, 14).unwrap());
    }

    #[test]
    fn history_flags_that_say_nothing_coherent_are_refused_by_name() {
        let e = history(None, None, Some("30d")).rule().unwrap_err().to_string();
        assert!(e.contains("--prior-window needs --prior-years"), "{e}");
        let e = history(None, Some(1), Some("all")).rule().unwrap_err().to_string();
        assert!(e.contains("--prior-window"), "{e}");
        let e = history(Some("60"), None, None).rule().unwrap_err().to_string();
        assert!(e.contains("--window \"60\""), "{e}");
    }
}
