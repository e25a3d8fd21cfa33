//! The paper's Fig. 3: a month of hourly air temperature of the bounds,
//! baselines, the cheapest safe RMPC and DDRMPC, with the floor.

use super::*;

/// The RMPC budget shown in Fig. 3: the smallest Ω without violation hours,
/// else the one with the fewest (ties: the smaller Ω).
pub fn representative_rmpc(metrics: &[StrategyMetrics]) -> Option<(&StrategyMetrics, bool)> {
    let sweep: Vec<&StrategyMetrics> = (0..=6)
        .filter_map(|o| metrics.iter().find(|m| m.name == format!("RMPC_{o}")))
        .collect();
    if let Some(m) = sweep.iter().find(|m| m.total.violation_hours == 0) {
        return Some((m, true));
    }
    sweep
        .iter()
        .min_by_key(|m| m.total.violation_hours)
        .map(|m| (*m, false))
}

/// Fig. 3's data: January of the decision hours (local standard time), or
/// the first month present; `None` without hours or strategies to show.
/// Point i of a strategy is x_{t_i+1}, drawn at t_i + 1 h, as the floor it is checked against.
pub fn fig3_data(
    site: &str,
    hours_utc: &[i64],
    trajectories: &[Trajectory],
    metrics: &[StrategyMetrics],
    schedule: &Schedule,
) -> Option<Fig3> {
    let months: Vec<String> = hours_utc.iter().map(|&t| local_month(schedule, t)).collect();
    let chosen = months
        .iter()
        .find(|m| m.ends_with("-01"))
        .or_else(|| months.first())?
        .clone();
    let year: i64 = chosen[..4].parse().ok()?;
    let month: u32 = chosen[5..].parse().ok()?;
    let offset_s = schedule.utc_offset_h as i64 * HOUR_S;
    let month_start_utc = unix_from_civil(year, month, 1, 0, 0, 0) - offset_s;
    let idx: Vec<usize> = (0..hours_utc.len()).filter(|&i| months[i] == chosen).collect();
    let x_of = |i: usize| (hours_utc[i] + HOUR_S - month_start_utc) as f64 / 86_400.0;

    let mut picks: Vec<(String, String, RGBColor)> = vec![
        ("PB".into(), "PB (perfect forecast)".into(), PB_COLOR),
        ("RBC".into(), "RBC".into(), RBC_COLOR),
        ("CEMPC".into(), "CEMPC".into(), CEMPC_COLOR),
    ];
    if let Some((m, safe)) = representative_rmpc(metrics) {
        let omega = m.name.trim_start_matches("RMPC_");
        let why = if safe { "smallest safe Ω" } else { "fewest violations" };
        picks.push((m.name.clone(), format!("RMPC Ω={omega} ({why})"), RMPC_COLOR));
    }
    picks.push(("DDRMPC".into(), "DDRMPC (ε=0.05)".into(), DDRMPC_COLOR));
    picks.push(("LOOP".into(), "LOOP (climate computer)".into(), LOOP_COLOR));

    let mut series: Vec<Series> = picks
        .into_iter()
        .filter_map(|(name, label, color)| {
            let traj = trajectories.iter().find(|t| t.name == name)?;
            Some(Series {
                label,
                color,
                stroke_px: 1,
                points: idx.iter().map(|&i| (x_of(i), traj.air_c[i])).collect(),
            })
        })
        .collect();
    if series.is_empty() {
        return None;
    }
    series.push(Series {
        label: "floor".into(),
        color: FLOOR_COLOR,
        stroke_px: 2,
        points: idx
            .iter()
            .map(|&i| (x_of(i), schedule.floor_c(hours_utc[i] + HOUR_S)))
            .collect(),
    });
    Some(Fig3 {
        title: format!(
            "{site}: air temperature against the floor, {}",
            month_title(year, month)
        ),
        year,
        month,
        series,
    })
}

pub(super) const MONTHS: [&str; 12] = [
    "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
];
pub(super) const MONTH_NAMES: [&str; 12] = [
    "January",
    "February",
    "March",
    "April",
    "May",
    "June",
    "July",
    "August",
    "September",
    "October",
    "November",
    "December",
];

pub(super) fn month_title(year: i64, month: u32) -> String {
    format!("{} {year}", MONTH_NAMES[(month as usize - 1) % 12])
}

/// `Jan 8` for day offset `d` from the first of (`year`, `month`).
pub(super) fn day_label(year: i64, month: u32, d: f64) -> String {
    let (_, m, day) = civil_from_days(days_from_civil(year, month, 1) + d.round() as i64);
    format!("{} {day}", MONTHS[(m as usize - 1) % 12])
}

pub(super) fn draw_fig3<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Fig3,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (plot_area, legend_area) = root.split_horizontally(w - LEGEND_W);
    let all = fig.series.iter().flat_map(|s| s.points.iter());
    let (x_max, y_lo, y_hi) = all.fold((0.0f64, f64::INFINITY, f64::NEG_INFINITY), |(x, lo, hi), p| {
        (x.max(p.0), lo.min(p.1), hi.max(p.1))
    });
    let (y0, y1) = pad_range(y_lo, y_hi, 0.04, 1.0);
    let x1 = x_max.max(1.0);
    let step = if x1 > 8.0 { 7 } else { 1 };
    let ticks: Vec<f64> = (0..=x1.floor() as i64).step_by(step).map(|d| d as f64).collect();
    let days: Vec<f64> = (0..=x1.floor() as i64).map(|d| d as f64).collect();
    let (year, month) = (fig.year, fig.month);
    let fmt = move |d: &f64| day_label(year, month, *d);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&fig.title, (FONT_FAMILY, 22))
        .margin(14)
        .x_label_area_size(56)
        .y_label_area_size(64)
        .build_cartesian_2d(
            TickedAxis {
                lo: 0.0,
                hi: x1,
                bold: ticks,
                light: days,
            },
            y0..y1,
        )?;
    chart
        .configure_mesh()
        .x_label_formatter(&fmt)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_desc("date (local standard time), hourly: air at the end of each decision hour")
        .y_desc("air temperature [°C]")
        .label_style((FONT_FAMILY, 15))
        .axis_desc_style((FONT_FAMILY, 17))
        .y_max_light_lines(1)
        .light_line_style(RGBColor(0xee, 0xee, 0xee))
        .bold_line_style(RGBColor(0xcc, 0xcc, 0xcc))
        .draw()?;
    // Last listed on top: the floor goes under the strategies, PB (which rides the floor) over all.
    for s in fig.series.iter().rev() {
        chart.draw_series(LineSeries::new(s.points.iter().copied(), style(s)))?;
    }
    let entries: Vec<(String, ShapeStyle, bool)> =
        fig.series.iter().map(|s| (s.label.clone(), style(s), false)).collect();
    draw_legend(&legend_area, &entries)?;
    root.present()
}
