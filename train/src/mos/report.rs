//! What the post-processing fit chose and measured, as text.

use super::*;

/// The validation score of one candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateScore {
    pub variable: &'static str,
    pub name: &'static str,
    /// RMSE per lead on the validation weeks [K or W/m²].
    pub rmse: Vec<f64>,
    pub mean_rmse: f64,
}

/// What the fit chose and measured.
#[derive(Debug, Clone, PartialEq)]
pub struct MosReport {
    pub scores: Vec<CandidateScore>,
    pub temp_choice: &'static str,
    pub solar_choice: &'static str,
    /// Eligible training issues, and of them the ones fitted (all after the choice).
    pub eligible_issues: usize,
    pub held_out_hours: usize,
    pub season: String,
}

impl MosReport {
    pub fn render(&self) -> String {
        let mut s = format!(
            "post-processing fitted on {} training issues of {} ({} calibration hours and their ±H windows held out)\n",
            self.eligible_issues, self.season, self.held_out_hours
        );
        for c in &self.scores {
            let rmse: Vec<String> = c.rmse.iter().map(|r| format!("{r:.3}")).collect();
            let chosen = if (c.variable == "temp" && c.name == self.temp_choice)
                || (c.variable == "solar" && c.name == self.solar_choice)
            {
                "  <- chosen"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "  {:<5} {:<36} validation RMSE per lead [{}], mean {:.3}{chosen}",
                c.variable,
                c.name,
                rmse.join(", "),
                c.mean_rmse
            );
        }
        s
    }
}
