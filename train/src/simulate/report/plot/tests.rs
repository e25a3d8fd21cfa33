//! The figures' data and pixels.

use ddrmpc_online::time::parse_utc;

use super::*;
use crate::simulate::metrics::Totals;
use crate::simulate::report::png::tests::decode_png;

fn metrics_of(name: &str, energy_mwh: f64, violation_hours: usize) -> StrategyMetrics {
    StrategyMetrics {
        name: name.into(),
        total: Totals {
            hours: 100,
            energy_mwh,
            violation_hours,
            violation_kh: violation_hours as f64 * 0.5,
            vented_mwh: 0.0,
            degree_minutes_below: 0.0,
        },
        months: Vec::new(),
        step_ms_p50: 1.0,
        step_ms_p99: 2.0,
    }
}

fn trajectory(name: &str, hours: usize, base_c: f64) -> Trajectory {
    Trajectory {
        name: name.into(),
        heating_w: vec![1.0; hours],
        air_c: (0..hours).map(|i| base_c + (i as f64 * 0.3).sin() * 3.0).collect(),
        degree_min_below: vec![0.0; hours],
        min_margin_k: vec![0.0; hours],
        vented_j: vec![0.0; hours],
        status: vec!["optimal"; hours],
        step_ms: vec![1.0; hours],
        final_state_c: vec![],
    }
}

/// Decision hours from Dec 31 19:00 EST to Jan 3 EST, a small all-strategy metric set.
fn sample() -> (Vec<i64>, Vec<Trajectory>, Vec<StrategyMetrics>, Schedule) {
    let schedule = Schedule {
        utc_offset_h: -5,
        ..Schedule::default()
    };
    let t0 = parse_utc("2018-01-01T00:00:00Z").unwrap();
    let hours: Vec<i64> = (0..72).map(|i| t0 + i * HOUR_S).collect();
    let names = [
        "PB",
        "RBC",
        "CEMPC",
        "RMPC_0",
        "RMPC_1",
        "RMPC_2",
        "RMPC_3",
        "DDRMPC",
        "DDRMPC_e10",
        "DDRMPC_e20",
        "DDRMPC_wide",
    ];
    let trajs = names
        .iter()
        .enumerate()
        .map(|(k, n)| trajectory(n, hours.len(), 20.0 + k as f64 * 0.4))
        .collect();
    let metrics = vec![
        metrics_of("PB", 10.0, 0),
        metrics_of("RBC", 13.0, 20),
        metrics_of("CEMPC", 9.9, 40),
        metrics_of("RMPC_0", 10.0, 38),
        metrics_of("RMPC_1", 11.0, 5),
        metrics_of("RMPC_2", 12.0, 0),
        metrics_of("RMPC_3", 13.0, 0),
        metrics_of("DDRMPC", 12.5, 0),
        metrics_of("DDRMPC_e10", 12.0, 1),
        metrics_of("DDRMPC_e20", 11.5, 2),
        metrics_of("DDRMPC_wide", 12.2, 0),
        metrics_of("DDRMPC_lead", 12.1, 0),
        metrics_of("DDRMPC_lead_e20", 11.2, 3),
    ];
    (hours, trajs, metrics, schedule)
}

fn has_pixel(rgb: &[u8], c: RGBColor) -> bool {
    rgb.chunks_exact(3).any(|p| p == [c.0, c.1, c.2])
}

fn polylines_with_stroke(svg: &str, c: RGBColor) -> usize {
    let stroke = format!("stroke=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2);
    svg.lines()
        .filter(|l| l.starts_with("<polyline") && l.contains(&stroke))
        .count()
}

#[test]
fn rmpc_shown_is_the_smallest_safe_budget() {
    let (_, _, metrics, _) = sample();
    let (m, safe) = representative_rmpc(&metrics).unwrap();
    assert_eq!((m.name.as_str(), safe), ("RMPC_2", true));
    let unsafe_only = vec![
        metrics_of("RMPC_0", 1.0, 9),
        metrics_of("RMPC_4", 2.0, 3),
        metrics_of("RMPC_5", 3.0, 3),
    ];
    let (m, safe) = representative_rmpc(&unsafe_only).unwrap();
    assert_eq!((m.name.as_str(), safe), ("RMPC_4", false));
    assert!(representative_rmpc(&[metrics_of("PB", 1.0, 0)]).is_none());
}

#[test]
fn tradeoff_points_are_extra_energy_against_violation_share() {
    let (_, _, metrics, _) = sample();
    let t = tradeoff_data("X", &metrics).unwrap();
    let tags: Vec<&str> = t.rmpc.iter().map(|p| p.tag.as_str()).collect();
    assert_eq!(tags, ["Ω=0", "Ω=1", "Ω=2", "Ω=3"]);
    // RMPC_1: 11 MWh against PB's 10 → +10 %; 5 of 100 hours → 5 %.
    assert!((t.rmpc[1].extra_energy_pct - 10.0).abs() < 1e-12);
    assert!((t.rmpc[1].violation_pct - 5.0).abs() < 1e-12);
    // Riskiest first; equal violation (0 %) → cheaper first.
    let tags: Vec<&str> = t.ddrmpc.iter().map(|p| p.tag.as_str()).collect();
    assert_eq!(tags, ["ε=0.20", "ε=0.10", "wide", "ε=0.05"]);
    let tags: Vec<&str> = t.ddrmpc_lead.iter().map(|p| p.tag.as_str()).collect();
    assert_eq!(tags, ["ε=0.20", "ε=0.05"]);
    let singles: Vec<&str> = t.singles.iter().map(|(p, _)| p.tag.as_str()).collect();
    assert_eq!(singles, ["RBC", "CEMPC", "PB"]);
    assert!(tradeoff_data("X", &metrics[1..]).is_none(), "no PB, no extra energy");
    assert_eq!(symlog_x(0.0), 0.0);
    assert!((symlog_x(0.09) - 1.0).abs() < 1e-12);
    assert!((symlog_x(9.99) - 3.0).abs() < 1e-12);
}

#[test]
fn fig3_takes_january_local_time_and_checked_hours() {
    let (hours, trajs, metrics, schedule) = sample();
    let fig = fig3_data("X", &hours, &trajs, &metrics, &schedule).unwrap();
    assert_eq!((fig.year, fig.month), (2018, 1));
    let labels: Vec<&str> = fig.series.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "PB (perfect forecast)",
            "RBC",
            "CEMPC",
            "RMPC Ω=2 (smallest safe Ω)",
            "DDRMPC (ε=0.05)",
            "floor"
        ]
    );
    // 00:00Z–04:00Z Jan 1 are Dec 31 EST: 72 − 5 January decision hours.
    let pb = &fig.series[0];
    assert_eq!(pb.points.len(), 67);
    // Decision 05:00Z = 00:00 EST is checked at 01:00 EST: 1/24 day, air_c[5].
    assert!((pb.points[0].0 - 1.0 / 24.0).abs() < 1e-12);
    assert_eq!(pb.points[0].1, trajs[0].air_c[5]);
    let floor = fig.series.last().unwrap();
    // Checked 06:00 EST is day (25 °C); 05:00 EST night (18 °C).
    assert_eq!(floor.points[4], (5.0 / 24.0, 18.0));
    assert_eq!(floor.points[5], (6.0 / 24.0, 25.0));
    assert_eq!(day_label(2018, 1, 7.0), "Jan 8");
    assert_eq!(day_label(2018, 1, 31.0), "Feb 1");
}

#[test]
fn figures_are_valid_svg_and_png_with_identical_bytes_on_rerun() {
    let (hours, trajs, metrics, schedule) = sample();
    let fig = fig3_data("Test site", &hours, &trajs, &metrics, &schedule).unwrap();
    let trade = tradeoff_data("Test site", &metrics).unwrap();
    let a = render_fig3(&fig).unwrap();
    let b = render_fig3(&fig).unwrap();
    assert_eq!(a, b, "Fig. 3 bytes differ between two renderings");
    assert!(a.svg.starts_with("<svg "));
    assert!(a.svg.trim_end().ends_with("</svg>"));
    for s in &fig.series {
        // One polyline for the data, one for its legend sample.
        assert_eq!(polylines_with_stroke(&a.svg, s.color), 2, "{}", s.label);
        assert!(
            a.svg.contains(&format!(">\n{}\n</text>", s.label)),
            "legend label {}",
            s.label
        );
    }
    assert!(a.svg.contains("air temperature [°C]"));
    assert!(a.svg.contains("Jan 1\n"));
    let (w, h, rgb) = decode_png(&a.png);
    assert_eq!((w, h), FIG3_SIZE);
    for s in &fig.series {
        assert!(has_pixel(&rgb, s.color), "no pixel of {}", s.label);
    }

    let c = render_tradeoff(&trade).unwrap();
    assert_eq!(c, render_tradeoff(&trade).unwrap());
    assert!(c.svg.starts_with("<svg "));
    assert_eq!(polylines_with_stroke(&c.svg, RMPC_COLOR), 2);
    assert_eq!(polylines_with_stroke(&c.svg, DDRMPC_COLOR), 2);
    assert_eq!(polylines_with_stroke(&c.svg, DDRMPC_LEAD_COLOR), 2);
    for label in [
        "RMPC Ω sweep (Ω = 0 … 6)",
        "DDRMPC frontier (ε, wide)",
        "DDRMPC_lead frontier (ε, wide)",
        "RBC",
        "CEMPC",
        "PB",
        "Ω=3",
        "wide",
    ] {
        assert!(c.svg.contains(&format!(">\n{label}\n</text>")), "label {label}");
    }
    // Every point a circle: 4 RMPC + 4 DDRMPC + 2 DDRMPC_lead + 3 singles, and 3 legend dots.
    assert_eq!(c.svg.matches("<circle").count(), 16);
    let (w, h, rgb) = decode_png(&c.png);
    assert_eq!((w, h), TRADEOFF_SIZE);
    for color in [
        RMPC_COLOR,
        DDRMPC_COLOR,
        DDRMPC_LEAD_COLOR,
        RBC_COLOR,
        CEMPC_COLOR,
        PB_COLOR,
    ] {
        assert!(has_pixel(&rgb, color));
    }
}

#[test]
fn plot_files_are_written_and_read_back() {
    let (hours, trajs, metrics, schedule) = sample();
    let files = plot_files("Test site", &hours, &trajs, &metrics, &schedule).unwrap();
    let names: Vec<&str> = files.iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        [
            "fig3_january.svg",
            "fig3_january.png",
            "energy_vs_violation.svg",
            "energy_vs_violation.png"
        ]
    );
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in &files {
        let path = dir.path().join(name);
        crate::formats::write_file_atomic(&path, bytes).unwrap();
        assert_eq!(&std::fs::read(&path).unwrap(), bytes, "{name}");
    }
    // Without PB only Fig. 3; without any of its strategies nothing.
    let no_pb: Vec<StrategyMetrics> = metrics.iter().filter(|m| m.name != "PB").cloned().collect();
    let files = plot_files("X", &hours, &trajs, &no_pb, &schedule).unwrap();
    assert_eq!(files.len(), 2);
    let none = plot_files("X", &hours, &trajs[3..4], &no_pb[..0], &schedule).unwrap();
    assert!(none.is_empty());
}
