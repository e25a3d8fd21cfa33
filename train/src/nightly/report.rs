//! The nightly evaluation's report: each night's set on the next day's
//! errors over the season, the adaptive scales, the fit time per night.

use std::fmt::Write;

use serde::Serialize;

use super::{Aci, DayScores, Night, Scales, ACI_SCALE_MAX, ACI_SCALE_MIN};
use crate::history::{spans_text, HistoryRule};

/// Coverage of each night's set on the next day, over the season.
#[derive(Debug, Clone, Serialize)]
pub struct SeasonCoverage {
    pub set: &'static str,
    pub samples: usize,
    pub inside: usize,
    pub fraction: f64,
    /// Days whose own coverage fell below 1 − ε.
    pub days_below_target: usize,
    pub days: usize,
}

/// Coverage of the nights' sets at their scales (`None`: calibrated θ).
pub fn season_coverage(nights: &[Night], scales: Option<&Scales>, epsilon: f64) -> Vec<SeasonCoverage> {
    type Get = fn(&DayScores) -> &Vec<f64>;
    let sets: [(&'static str, Get, Option<&Vec<f64>>); 3] = [
        ("ambient", |d| &d.ambient, scales.map(|s| &s.ambient)),
        ("solar", |d| &d.solar, scales.map(|s| &s.solar)),
        (
            "solar (clear-sky units)",
            |d| &d.clear_sky,
            scales.map(|s| &s.clear_sky),
        ),
    ];
    sets.iter()
        .map(|(name, get, sc)| {
            let (mut samples, mut inside, mut below, mut days) = (0, 0, 0, 0);
            for (j, n) in nights.iter().enumerate() {
                let day = get(&n.scores);
                if day.is_empty() {
                    continue;
                }
                let s = sc.map_or(1.0, |v| v[j]);
                let ins = day.iter().filter(|&&r| r <= s).count();
                samples += day.len();
                inside += ins;
                days += 1;
                below += ((ins as f64) < (1.0 - epsilon) * day.len() as f64) as usize;
            }
            SeasonCoverage {
                set: name,
                samples,
                inside,
                fraction: if samples > 0 {
                    inside as f64 / samples as f64
                } else {
                    0.0
                },
                days_below_target: below,
                days,
            }
        })
        .collect()
}

/// The nightly part of the report, as Markdown.
pub fn report_markdown(
    nights: &[Night],
    rule: &HistoryRule,
    coverage: &[SeasonCoverage],
    aci: &[(Aci, Scales, Vec<SeasonCoverage>)],
) -> String {
    let mut s = String::new();
    let fit_s: Vec<f64> = nights.iter().map(|n| n.fit_s).collect();
    let mut sorted = fit_s.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    let kept = nights.iter().filter(|n| n.kept_previous.is_some()).count();
    let _ = writeln!(s, "## Nightly retraining\n");
    let _ = writeln!(
        s,
        "History rule: {rule}. {} nights; fit time per night (post-processing and both calibration designs) median {median:.2} s, max {:.2} s, total {:.0} s of CPU.",
        nights.len(),
        sorted.last().copied().unwrap_or(0.0),
        fit_s.iter().sum::<f64>()
    );
    if kept > 0 {
        let first = nights.iter().find_map(|n| n.kept_previous.as_deref()).unwrap_or("");
        let _ = writeln!(s, "\n{kept} nights kept the previous artifact (the first: {first}).");
    }
    if let (Some(first), Some(last)) = (nights.first(), nights.last()) {
        let _ = writeln!(
            s,
            "\nFirst night's spans: {}; last night's: {}.",
            spans_text(&first.spans),
            spans_text(&last.spans)
        );
    }
    let table = |s: &mut String, title: &str, c: &[SeasonCoverage]| {
        let _ = writeln!(
            s,
            "\n{title}\n\n| set | next-day samples | inside | coverage | days below 1 − ε |\n|---|---:|---:|---:|---:|"
        );
        for r in c {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.4} | {} of {} |",
                r.set, r.samples, r.inside, r.fraction, r.days_below_target, r.days
            );
        }
    };
    table(
        &mut s,
        "Each night's calibrated set on the next day's errors:",
        coverage,
    );
    for (a, scales, c) in aci {
        let at_clamp = |v: &Vec<f64>| {
            v.iter()
                .filter(|&&x| x <= ACI_SCALE_MIN * 1.0001 || x >= ACI_SCALE_MAX / 1.0001)
                .count()
        };
        table(
            &mut s,
            &format!(
                "Adaptive θ (γ = {}, target miss rate {}): coverage at the scales the controllers used:",
                a.gamma, a.target
            ),
            c,
        );
        let summary = |name: &str, v: &Vec<f64>| {
            let mut x = v.clone();
            x.sort_by(f64::total_cmp);
            format!(
                "{name}: scale min {:.3}, median {:.3}, max {:.3}, {} days at the clamp",
                x.first().copied().unwrap_or(1.0),
                x.get(x.len() / 2).copied().unwrap_or(1.0),
                x.last().copied().unwrap_or(1.0),
                at_clamp(v)
            )
        };
        let _ = writeln!(
            s,
            "\n{}; {}; {}.",
            summary("ambient", &scales.ambient),
            summary("solar", &scales.solar),
            summary("clear-sky", &scales.clear_sky)
        );
    }
    s
}
