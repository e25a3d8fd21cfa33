//! The energy–violation trade-off: the RMPC Ω sweep and the DDRMPC
//! frontiers on a symmetric-log violation axis.

use plotters::coord::types::RangedCoordf64;

use super::*;

/// Position of violation share `v_pct` on the trade-off axis.
pub fn symlog_x(v_pct: f64) -> f64 {
    (1.0 + v_pct.max(0.0) / SYMLOG_KNEE_PCT).log10()
}

/// The trade-off plot's data; `None` without PB energy (extra energy is undefined).
pub fn tradeoff_data(site: &str, metrics: &[StrategyMetrics]) -> Option<Tradeoff> {
    let pb = metrics
        .iter()
        .find(|m| m.name == "PB")
        .map(|m| m.total.energy_mwh)
        .filter(|e| *e > 0.0)?;
    let point = |m: &StrategyMetrics, tag: String| TradeoffPoint {
        tag,
        violation_pct: m.total.violation_pct(),
        extra_energy_pct: extra_energy_pct(m.total.energy_mwh, pb),
    };
    let rmpc: Vec<TradeoffPoint> = (0..=6)
        .filter_map(|o| {
            let m = metrics.iter().find(|m| m.name == format!("RMPC_{o}"))?;
            Some(point(m, format!("Ω={o}")))
        })
        .collect();
    let frontier = |names: &[(&str, &str)]| -> Vec<TradeoffPoint> {
        let mut points: Vec<TradeoffPoint> = names
            .iter()
            .filter_map(|(name, tag)| {
                let m = metrics.iter().find(|m| m.name == *name)?;
                Some(point(m, tag.to_string()))
            })
            .collect();
        // A frontier runs from risky and cheap to safe and dear.
        points.sort_by(|a, b| {
            b.violation_pct
                .total_cmp(&a.violation_pct)
                .then(a.extra_energy_pct.total_cmp(&b.extra_energy_pct))
        });
        points
    };
    let ddrmpc = frontier(&[
        ("DDRMPC_e30", "ε=0.30"),
        ("DDRMPC_e20", "ε=0.20"),
        ("DDRMPC_e10", "ε=0.10"),
        ("DDRMPC", "ε=0.05"),
        ("DDRMPC_wide", "wide"),
    ]);
    let ddrmpc_lead = frontier(&[
        ("DDRMPC_lead_e30", "ε=0.30"),
        ("DDRMPC_lead_e20", "ε=0.20"),
        ("DDRMPC_lead_e10", "ε=0.10"),
        ("DDRMPC_lead", "ε=0.05"),
        ("DDRMPC_lead_wide", "wide"),
    ]);
    let ddrmpc_lcs = frontier(&[
        ("DDRMPC_lcs_e30", "ε=0.30"),
        ("DDRMPC_lcs_e20", "ε=0.20"),
        ("DDRMPC_lcs_e10", "ε=0.10"),
        ("DDRMPC_lcs", "ε=0.05"),
        ("DDRMPC_lcs_wide", "wide"),
    ]);
    let ddrmpc_reg = frontier(&[
        ("DDRMPC_reg_e30", "ε=0.30"),
        ("DDRMPC_reg_e20", "ε=0.20"),
        ("DDRMPC_reg_e10", "ε=0.10"),
        ("DDRMPC_reg", "ε=0.05"),
        ("DDRMPC_reg_wide", "wide"),
    ]);
    let sweep: Vec<(String, String)> = crate::simulate::climate_computer::LOOP_MARGINS_K
        .iter()
        .map(|&m| (crate::simulate::climate_computer::margin_name(m), format!("{m:.2} K")))
        .collect();
    let sweep_refs: Vec<(&str, &str)> = sweep.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
    let loop_sweep = frontier(&sweep_refs);
    let singles = [
        ("RBC", RBC_COLOR),
        ("CEMPC", CEMPC_COLOR),
        ("PB", PB_COLOR),
        ("PB_sub", PB_SUB_COLOR),
        ("LOOP", LOOP_COLOR),
    ]
    .iter()
    .filter_map(|(name, color)| {
        let m = metrics.iter().find(|m| m.name == *name)?;
        Some((point(m, name.to_string()), *color))
    })
    .collect();
    Some(Tradeoff {
        title: format!("{site}: extra heating energy against floor violations"),
        rmpc,
        ddrmpc,
        ddrmpc_lead,
        ddrmpc_lcs,
        ddrmpc_reg,
        loop_sweep,
        singles,
    })
}

pub(super) fn symlog_ticks(x_max: f64) -> (Vec<(f64, String)>, Vec<f64>) {
    let mut bold = Vec::new();
    let mut light = Vec::new();
    for (v, label) in [
        (0.0, "0"),
        (0.01, "0.01"),
        (0.1, "0.1"),
        (1.0, "1"),
        (10.0, "10"),
        (100.0, "100"),
    ] {
        if symlog_x(v) <= x_max {
            bold.push((symlog_x(v), label.to_string()));
        }
        if v > 0.0 {
            for k in 2..10 {
                let u = symlog_x(v * k as f64);
                if u <= x_max && v < 100.0 {
                    light.push(u);
                }
            }
        }
    }
    (bold, light)
}

/// The trade-off chart on its axes of [`tradeoff_chart`].
type TradeoffChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<TickedAxis, RangedCoordf64>>;

pub(super) fn draw_tradeoff<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    t: &Tradeoff,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (plot_area, legend_area) = root.split_horizontally(w - LEGEND_W);
    let mut chart = tradeoff_chart(&plot_area, t)?;
    let tag_font = (FONT_FAMILY, 14).into_font();
    let mut entries = Vec::new();
    draw_curves(&mut chart, t, &tag_font, &mut entries)?;
    draw_singles(&mut chart, t, &tag_font, &mut entries)?;
    draw_legend(&legend_area, &entries)?;
    root.present()
}

/// The axes' extent (x0, x1, y0, y1): every point, 0 % and 1 % violation
/// shown, room left of 0 % for the RMPC tags.
fn tradeoff_extent(t: &Tradeoff) -> (f64, f64, f64, f64) {
    let all: Vec<&TradeoffPoint> = t
        .rmpc
        .iter()
        .chain(&t.ddrmpc)
        .chain(&t.ddrmpc_lead)
        .chain(&t.ddrmpc_lcs)
        .chain(&t.ddrmpc_reg)
        .chain(&t.loop_sweep)
        .chain(t.singles.iter().map(|(p, _)| p))
        .collect();
    let x_hi = all.iter().map(|p| symlog_x(p.violation_pct)).fold(0.0f64, f64::max);
    let (y_lo, y_hi) = all.iter().fold((0.0f64, 0.0f64), |(lo, hi), p| {
        (lo.min(p.extra_energy_pct), hi.max(p.extra_energy_pct))
    });
    let (y0, y1) = pad_range(y_lo, y_hi, 0.08, 10.0);
    let x1 = (x_hi * 1.08).max(symlog_x(1.0));
    // Room left of 0 % for the RMPC tags, which sit left of their points.
    let x0 = -0.10 * x1;
    (x0, x1, y0, y1)
}

/// The chart with its caption, symmetric-log violation axis and mesh drawn.
fn tradeoff_chart<'a, DB: DrawingBackend>(
    plot_area: &'a DrawingArea<DB, Shift>,
    t: &Tradeoff,
) -> Result<TradeoffChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (x0, x1, y0, y1) = tradeoff_extent(t);
    let (bold, light) = symlog_ticks(x1);
    let labels = bold.clone();
    let fmt = move |u: &f64| {
        labels
            .iter()
            .find(|(b, _)| (b - u).abs() < 1e-9)
            .map_or_else(String::new, |(_, l)| l.clone())
    };
    let mut chart = ChartBuilder::on(plot_area)
        .caption(&t.title, (FONT_FAMILY, 22))
        .margin(14)
        .x_label_area_size(56)
        .y_label_area_size(64)
        .build_cartesian_2d(
            TickedAxis {
                lo: x0,
                hi: x1,
                bold: bold.iter().map(|(u, _)| *u).collect(),
                light,
            },
            y0..y1,
        )?;
    chart
        .configure_mesh()
        .x_label_formatter(&fmt)
        .y_label_formatter(&|v| format!("{v:+.0}"))
        .x_desc("floor violations [% of checked hours] (axis log10(1 + v / 0.01 %))")
        .y_desc("extra heating energy over PB [%]")
        .label_style((FONT_FAMILY, 15))
        .axis_desc_style((FONT_FAMILY, 17))
        .y_max_light_lines(1)
        .light_line_style(RGBColor(0xf2, 0xf2, 0xf2))
        .bold_line_style(RGBColor(0xcc, 0xcc, 0xcc))
        .draw()?;
    Ok(chart)
}

/// One curve of the plot: its points, colour, legend label, and the side
/// and offset [px] of the tags beside its points.
type Curve<'t> = (&'t Vec<TradeoffPoint>, RGBColor, &'static str, HPos, i32);

/// The plot's curves in drawing order: the RMPC sweep (tags on the left),
/// the four DDRMPC frontiers and the LOOP margin sweep.
fn curves(t: &Tradeoff) -> [Curve<'_>; 6] {
    [
        (&t.rmpc, RMPC_COLOR, "RMPC Ω sweep (Ω = 0 … 6)", HPos::Right, -8),
        (&t.ddrmpc, DDRMPC_COLOR, "DDRMPC frontier (ε, wide)", HPos::Left, 8),
        (
            &t.ddrmpc_lead,
            DDRMPC_LEAD_COLOR,
            "DDRMPC_lead frontier (ε, wide)",
            HPos::Left,
            8,
        ),
        (
            &t.ddrmpc_lcs,
            DDRMPC_LCS_COLOR,
            "DDRMPC_lcs frontier (ε, wide)",
            HPos::Left,
            8,
        ),
        (
            &t.ddrmpc_reg,
            DDRMPC_REG_COLOR,
            "DDRMPC_reg frontier (ε, wide)",
            HPos::Left,
            8,
        ),
        (
            &t.loop_sweep,
            LOOP_COLOR,
            "LOOP margin sweep (0 … 1.5 K)",
            HPos::Left,
            8,
        ),
    ]
}

/// Each non-empty curve as a line with tagged points; adds its legend entry.
fn draw_curves<DB: DrawingBackend>(
    chart: &mut TradeoffChart<'_, DB>,
    t: &Tradeoff,
    tag_font: &FontDesc,
    entries: &mut Vec<(String, ShapeStyle, bool)>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (points, color, label, side, dx) in curves(t) {
        if points.is_empty() {
            continue;
        }
        let st = color.stroke_width(2);
        let xy: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (symlog_x(p.violation_pct), p.extra_energy_pct))
            .collect();
        chart.draw_series(LineSeries::new(xy.iter().copied(), st))?;
        chart.draw_series(points.iter().zip(&xy).map(|(p, &c)| {
            EmptyElement::at(c)
                + Circle::new((0, 0), 5, color.filled())
                + Text::new(
                    p.tag.clone(),
                    (dx, 0),
                    tag_font.clone().color(&color).pos(Pos::new(side, VPos::Center)),
                )
        }))?;
        entries.push((label.to_string(), st, false));
    }
    Ok(())
}

/// The single strategies (RBC, CEMPC, PB, …) as large tagged points; adds
/// their legend entries.
fn draw_singles<DB: DrawingBackend>(
    chart: &mut TradeoffChart<'_, DB>,
    t: &Tradeoff,
    tag_font: &FontDesc,
    entries: &mut Vec<(String, ShapeStyle, bool)>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (p, color) in &t.singles {
        let c = (symlog_x(p.violation_pct), p.extra_energy_pct);
        chart.draw_series(std::iter::once(
            EmptyElement::at(c)
                + Circle::new((0, 0), 7, color.filled())
                + Text::new(p.tag.clone(), (10, -8), tag_font.clone().color(color)),
        ))?;
        entries.push((p.tag.clone(), color.stroke_width(2), true));
    }
    Ok(())
}
