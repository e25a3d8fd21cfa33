//! Tables I–III (ARCHITECTURE §8) as Markdown and CSV, and the frontier comparison.
//!
//! Layout (rows = strategies, in report order; the paper's tables also list
//! one method per row):
//! - Table I, heating energy [MWh]: one column per month of the evaluation
//!   season (local standard time), then the season total;
//! - Table II, floor violations: per month the share of checked hours below
//!   the floor [%] and the amount [K·h], then the season total;
//! - Table III, season totals: energy, extra energy over PB [%], violation
//!   hours (count and %), violation amount, vented heat, step time p50 / p99.
//!
//! Frontier against frontier: for each DDRMPC point, the RMPC extra energy
//! at the same violation share, interpolated linearly along the Ω sweep
//! (first crossing as Ω grows, i.e. the cheapest RMPC budget reaching that
//! level); "not reached" when no Ω of the sweep is that safe.

use std::fmt::Write as _;

use crate::simulate::metrics::{extra_energy_pct, StrategyMetrics, Totals};

/// A finished table in both formats.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub title: String,
    pub markdown: String,
    pub csv: String,
}

fn months_of(metrics: &[StrategyMetrics]) -> Vec<String> {
    let mut months: Vec<String> = metrics
        .iter()
        .flat_map(|m| m.months.iter().map(|(k, _)| k.clone()))
        .collect();
    months.sort();
    months.dedup();
    months
}

fn month_totals<'a>(m: &'a StrategyMetrics, month: &str) -> Option<&'a Totals> {
    m.months.iter().find(|(k, _)| k == month).map(|(_, t)| t)
}

fn md_row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn md_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = md_row(header);
    let sep: Vec<String> = header
        .iter()
        .enumerate()
        .map(|(i, _)| if i == 0 { "---".into() } else { "---:".into() })
        .collect();
    s.push_str(&md_row(&sep));
    for r in rows {
        s.push_str(&md_row(r));
    }
    s
}

fn csv_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.join(","));
        s.push('\n');
    }
    s
}

fn pb_energy(metrics: &[StrategyMetrics]) -> Option<f64> {
    metrics
        .iter()
        .find(|m| m.name == "PB")
        .map(|m| m.total.energy_mwh)
        .filter(|e| *e > 0.0)
}

/// Table I: heating energy per month [MWh].
pub fn table_energy(metrics: &[StrategyMetrics]) -> Table {
    let months = months_of(metrics);
    let mut header = vec!["strategy".to_string()];
    header.extend(months.iter().cloned());
    header.push("total".into());
    let rows = |digits: usize| -> Vec<Vec<String>> {
        metrics
            .iter()
            .map(|m| {
                let mut r = vec![m.name.clone()];
                for mo in &months {
                    r.push(month_totals(m, mo).map_or(String::new(), |t| format!("{:.*}", digits, t.energy_mwh)));
                }
                r.push(format!("{:.*}", digits, m.total.energy_mwh));
                r
            })
            .collect()
    };
    Table {
        title: "Table I: heating energy per month [MWh]".into(),
        markdown: md_table(&header, &rows(2)),
        csv: csv_table(&header, &rows(6)),
    }
}

/// Table II: floor violations per month, share of hours [%] and amount [K·h].
pub fn table_violation(metrics: &[StrategyMetrics]) -> Table {
    let months = months_of(metrics);
    let mut md_header = vec!["strategy".to_string()];
    md_header.extend(months.iter().map(|m| format!("{m} % (K·h)")));
    md_header.push("total % (K·h)".into());
    let mut csv_header = vec!["strategy".to_string()];
    for m in months.iter().map(String::as_str).chain(["total"]) {
        csv_header.push(format!("{m}_violation_pct"));
        csv_header.push(format!("{m}_violation_kh"));
    }
    let mut md_rows = Vec::new();
    let mut csv_rows = Vec::new();
    for m in metrics {
        let mut md = vec![m.name.clone()];
        let mut csv = vec![m.name.clone()];
        let cells: Vec<Option<&Totals>> = months
            .iter()
            .map(|mo| month_totals(m, mo))
            .chain([Some(&m.total)])
            .collect();
        for t in cells {
            match t {
                Some(t) => {
                    md.push(format!("{:.2} ({:.1})", t.violation_pct(), t.violation_kh));
                    csv.push(format!("{:.6}", t.violation_pct()));
                    csv.push(format!("{:.6}", t.violation_kh));
                }
                None => {
                    md.push(String::new());
                    csv.extend([String::new(), String::new()]);
                }
            }
        }
        md_rows.push(md);
        csv_rows.push(csv);
    }
    Table {
        title: "Table II: floor violations per month, share of checked hours [%] (amount [K·h])".into(),
        markdown: md_table(&md_header, &md_rows),
        csv: csv_table(&csv_header, &csv_rows),
    }
}

/// Table III: season totals.
pub fn table_totals(metrics: &[StrategyMetrics]) -> Table {
    let pb = pb_energy(metrics);
    let header: Vec<String> = [
        "strategy",
        "energy_mwh",
        "extra_energy_pct",
        "violation_hours",
        "violation_pct",
        "violation_kh",
        "degree_minutes_below",
        "vented_mwh",
        "step_ms_p50",
        "step_ms_p99",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows = |md: bool| -> Vec<Vec<String>> {
        metrics
            .iter()
            .map(|m| {
                let t = &m.total;
                let extra = pb.map_or(String::new(), |pb| {
                    let x = extra_energy_pct(t.energy_mwh, pb);
                    if md {
                        format!("{x:+.1}")
                    } else {
                        format!("{x:.6}")
                    }
                });
                if md {
                    vec![
                        m.name.clone(),
                        format!("{:.2}", t.energy_mwh),
                        extra,
                        t.violation_hours.to_string(),
                        format!("{:.3}", t.violation_pct()),
                        format!("{:.2}", t.violation_kh),
                        format!("{:.1}", t.degree_minutes_below),
                        format!("{:.2}", t.vented_mwh),
                        format!("{:.2}", m.step_ms_p50),
                        format!("{:.2}", m.step_ms_p99),
                    ]
                } else {
                    vec![
                        m.name.clone(),
                        format!("{:.6}", t.energy_mwh),
                        extra,
                        t.violation_hours.to_string(),
                        format!("{:.6}", t.violation_pct()),
                        format!("{:.6}", t.violation_kh),
                        format!("{:.6}", t.degree_minutes_below),
                        format!("{:.6}", t.vented_mwh),
                        format!("{:.4}", m.step_ms_p50),
                        format!("{:.4}", m.step_ms_p99),
                    ]
                }
            })
            .collect()
    };
    let md_header: Vec<String> = [
        "strategy",
        "energy [MWh]",
        "extra over PB [%]",
        "violation hours",
        "violation [%]",
        "violation [K·h]",
        "below floor [K·min]",
        "vented [MWh]",
        "step p50 [ms]",
        "step p99 [ms]",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    Table {
        title: "Table III: season totals".into(),
        markdown: md_table(&md_header, &rows(true)),
        csv: csv_table(&header, &rows(false)),
    }
}

/// One DDRMPC point against the RMPC sweep at the same violation share.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierPoint {
    pub name: String,
    pub violation_pct: f64,
    pub extra_energy_pct: f64,
    /// RMPC extra energy at the same violation share, `None` if the sweep never gets that safe.
    pub rmpc_extra_energy_pct: Option<f64>,
}

/// Interpolate the RMPC sweep (points (violation %, extra %) in Ω order) at `target`.
pub fn interpolate_sweep(sweep: &[(f64, f64)], target: f64) -> Option<f64> {
    if let Some(&(v0, e0)) = sweep.first() {
        if target >= v0 {
            return Some(e0);
        }
    }
    for w in sweep.windows(2) {
        let ((v0, e0), (v1, e1)) = (w[0], w[1]);
        if v0 >= target && target >= v1 {
            if v0 == v1 {
                return Some(e0);
            }
            return Some(e0 + (e1 - e0) * (v0 - target) / (v0 - v1));
        }
    }
    None
}

/// The frontier comparison (needs PB and the RMPC sweep); empty otherwise.
pub fn frontier(metrics: &[StrategyMetrics]) -> Vec<FrontierPoint> {
    let Some(pb) = pb_energy(metrics) else {
        return Vec::new();
    };
    let sweep: Vec<(f64, f64)> = (0..=6)
        .filter_map(|o| metrics.iter().find(|m| m.name == format!("RMPC_{o}")))
        .map(|m| (m.total.violation_pct(), extra_energy_pct(m.total.energy_mwh, pb)))
        .collect();
    metrics
        .iter()
        .filter(|m| m.name.starts_with("DDRMPC") || m.name.starts_with("LOOP"))
        .map(|m| {
            let v = m.total.violation_pct();
            FrontierPoint {
                name: m.name.clone(),
                violation_pct: v,
                extra_energy_pct: extra_energy_pct(m.total.energy_mwh, pb),
                rmpc_extra_energy_pct: if sweep.is_empty() {
                    None
                } else {
                    interpolate_sweep(&sweep, v)
                },
            }
        })
        .collect()
}

/// The frontier comparison as a table.
pub fn table_frontier(points: &[FrontierPoint]) -> Table {
    let header: Vec<String> = [
        "strategy",
        "violation_pct",
        "extra_energy_pct",
        "rmpc_extra_energy_pct_at_same_violation",
        "ddrmpc_minus_rmpc_pct",
        "ratio_to_rmpc",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let md_header: Vec<String> = [
        "strategy",
        "violation [%]",
        "extra over PB [%]",
        "RMPC extra at same violation [%]",
        "DDRMPC − RMPC [points]",
        "ratio to RMPC",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut md_rows = Vec::new();
    let mut csv_rows = Vec::new();
    for p in points {
        let (r_md, d_md, r_csv, d_csv) = match p.rmpc_extra_energy_pct {
            Some(r) => (
                format!("{r:+.1}"),
                format!("{:+.1}", p.extra_energy_pct - r),
                format!("{r:.6}"),
                format!("{:.6}", p.extra_energy_pct - r),
            ),
            None => ("not reached".into(), String::new(), String::new(), String::new()),
        };
        // Extra energy over RMPC's at the same violation share (the 0.8 goal);
        // only where RMPC's extra is positive, else the ratio says nothing.
        let ratio = p
            .rmpc_extra_energy_pct
            .filter(|&r| r > 0.0)
            .map(|r| p.extra_energy_pct / r);
        let (q_md, q_csv) = match ratio {
            Some(q) => (format!("{q:.2}"), format!("{q:.6}")),
            None => (String::new(), String::new()),
        };
        md_rows.push(vec![
            p.name.clone(),
            format!("{:.3}", p.violation_pct),
            format!("{:+.1}", p.extra_energy_pct),
            r_md,
            d_md,
            q_md,
        ]);
        csv_rows.push(vec![
            p.name.clone(),
            format!("{:.6}", p.violation_pct),
            format!("{:.6}", p.extra_energy_pct),
            r_csv,
            d_csv,
            q_csv,
        ]);
    }
    Table {
        title: "Frontier: DDRMPC and LOOP against the RMPC Ω sweep at equal violation share".into(),
        markdown: md_table(&md_header, &md_rows),
        csv: csv_table(&header, &csv_rows),
    }
}

/// All tables in one Markdown document.
pub fn tables_markdown(preamble: &str, tables: &[&Table]) -> String {
    let mut s = String::new();
    s.push_str(preamble);
    for t in tables {
        let _ = write!(s, "\n## {}\n\n{}", t.title, t.markdown);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_interpolation_finds_the_first_crossing() {
        // Ω = 0..3: violations 30, 10, 0, 0 %; extra energy 0, 20, 40, 60 %.
        let sweep = [(30.0, 0.0), (10.0, 20.0), (0.0, 40.0), (0.0, 60.0)];
        assert_eq!(interpolate_sweep(&sweep, 20.0), Some(10.0));
        assert_eq!(interpolate_sweep(&sweep, 5.0), Some(30.0));
        assert_eq!(interpolate_sweep(&sweep, 0.0), Some(40.0));
        assert_eq!(interpolate_sweep(&sweep, 50.0), Some(0.0));
        // A sweep that never reaches zero.
        assert_eq!(interpolate_sweep(&[(3.0, 0.0), (1.0, 10.0)], 0.0), None);
    }
}
