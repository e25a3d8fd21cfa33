//! The audit as text and its summaries (failed checks, coverage line).

use super::{AuditReport, AuditSeason, Check, SetAudit};

/// One set's audit as text.
pub(super) fn write_set(f: &mut std::fmt::Formatter<'_>, s: &SetAudit) -> std::fmt::Result {
    let mark = |ok: bool| if ok { "ok  " } else { "FAIL" };
    writeln!(
        f,
        "\n{}: N_train {}, SV {}, BSV {}, N_calib {}, k* {}, theta {:.6}",
        s.name, s.n_train, s.n_sv, s.n_bsv, s.n_calib, s.order_statistic_k, s.theta
    )?;
    for c in &s.checks {
        writeln!(f, "  [{}] {}: {}", mark(c.ok), c.name, c.detail)?;
    }
    let c = &s.coverage;
    writeln!(
        f,
        "  coverage {}/{} = {:.4} ({:.0} % CI {:.4} .. {:.4}; target >= {:.4})",
        c.inside,
        c.samples,
        c.fraction,
        100.0 * c.confidence,
        c.ci_low,
        c.ci_high,
        1.0 - s.epsilon
    )?;
    writeln!(f, "  guarantee: {}", s.guarantee)?;
    for p in &s.prefixes {
        let c = &p.coverage;
        writeln!(
            f,
            "  lead-aware, first {} lead(s): theta {:.6}, coverage {c}",
            p.leads, p.theta
        )?;
    }
    Ok(())
}

impl AuditReport {
    /// Every check of the report, its own and each set's.
    pub fn all_checks(&self) -> Vec<&Check> {
        self.checks
            .iter()
            .chain(&self.ambient.checks)
            .chain(&self.solar.checks)
            .chain(self.solar_clear_sky.iter().flat_map(|s| &s.checks))
            .chain(
                self.solar_regimes
                    .iter()
                    .flat_map(|g| g.checks.iter().chain(g.set.iter().flat_map(|s| &s.checks))),
            )
            .collect()
    }

    /// The failed checks as `name: detail`, in report order.
    pub fn failed_checks(&self) -> Vec<String> {
        self.all_checks()
            .into_iter()
            .filter(|c| !c.ok)
            .map(|c| format!("{}: {}", c.name, c.detail))
            .collect()
    }

    /// One line: the measured coverage of each set.
    pub fn coverage_line(&self) -> String {
        let mut parts = vec![
            format!(
                "ambient {}/{}",
                self.ambient.coverage.inside, self.ambient.coverage.samples
            ),
            format!("solar {}/{}", self.solar.coverage.inside, self.solar.coverage.samples),
        ];
        if let Some(cs) = &self.solar_clear_sky {
            parts.push(format!("clear-sky {}/{}", cs.coverage.inside, cs.coverage.samples));
        }
        format!(
            "coverage on {} .. {}: {} inside",
            self.season_utc[0],
            self.season_utc[1],
            parts.join(", ")
        )
    }
}

impl std::fmt::Display for AuditReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "audit of site {} on the {} season {} .. {}",
            self.site,
            match self.season {
                AuditSeason::Train => "Train",
                AuditSeason::Eval => "Eval",
                AuditSeason::Unseen(_) => "unseen recent",
            },
            self.season_utc[0],
            self.season_utc[1]
        )?;
        let mark = |ok: bool| if ok { "ok  " } else { "FAIL" };
        for c in &self.checks {
            writeln!(f, "  [{}] {}: {}", mark(c.ok), c.name, c.detail)?;
        }
        for s in [&self.ambient, &self.solar].into_iter().chain(&self.solar_clear_sky) {
            write_set(f, s)?;
        }
        for g in &self.solar_regimes {
            writeln!(
                f,
                "\nsolar regime {}: {} training-season hours (recomputed {}), {} hours in the measured season",
                g.regime, g.season_hours, g.season_hours_recomputed, g.measured_hours
            )?;
            for c in &g.checks {
                writeln!(f, "  [{}] {}: {}", mark(c.ok), c.name, c.detail)?;
            }
            match &g.set {
                Some(s) => write_set(f, s)?,
                None => {
                    writeln!(
                        f,
                        "  no set of its own: the pooled clear-sky set decides (its guarantee is marginal, not per regime)"
                    )?;
                    for (k, c) in g.pooled_prefix_coverage.iter().enumerate() {
                        writeln!(
                            f,
                            "  pooled set on this regime, first {} lead(s): coverage {c}, not checked",
                            k + 1
                        )?;
                    }
                }
            }
        }
        let c = &self.joint;
        writeln!(f, "\njoint D_ambient x D_solar: coverage {c}")?;
        writeln!(f, "  {}", self.joint_guarantee)?;
        writeln!(
            f,
            "  (intervals treat the hourly samples as independent; overlapping windows make them nominal)"
        )?;
        writeln!(f, "\naudit {}", if self.passed { "passed" } else { "FAILED" })
    }
}
