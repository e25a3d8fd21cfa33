//! The evaluation's two figures (ARCHITECTURE §8), each as SVG and PNG:
//! - `fig3_january`: the paper's Fig. 3, hourly air temperature x_{t+1} of
//!   PB, RBC, CEMPC, the cheapest safe RMPC budget, DDRMPC and the floor over
//!   January (local standard time), or the season's first month without one;
//! - `energy_vs_violation`: extra energy over PB [%] against violation
//!   [% of checked hours], the RMPC Ω sweep and the DDRMPC frontier as two
//!   curves, RBC, CEMPC and PB as points. The violation axis is
//!   log10(1 + v / 0.01 %): linear near 0, so the safe strategies (0 to 1 %)
//!   and CEMPC (tens of %) both stay readable, and 0 % can be drawn.
//!
//! Text uses the embedded DejaVu Sans (`train/assets/fonts`, Bitstream Vera
//! licence) through [`super::typeset`], so the PNGs do not depend on the
//! machine's fonts. The PNG is rendered into a memory buffer and encoded with
//! the png crate ([`super::png`]), which keeps the bytes a function of the input alone.

use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::time::{civil_from_days, days_from_civil, unix_from_civil, HOUR_S};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::png::encode_png_rgb;
use super::typeset::{font, Typeset};
use crate::simulate::metrics::{extra_energy_pct, local_month, StrategyMetrics};
use crate::simulate::strategies::Trajectory;

const FONT_FAMILY: &str = "sans-serif";

pub const FIG3_SIZE: (u32, u32) = (1600, 640);
pub const TRADEOFF_SIZE: (u32, u32) = (1200, 760);
const LEGEND_W: u32 = 330;

/// Violation share [%] at which the trade-off axis turns from linear to logarithmic.
const SYMLOG_KNEE_PCT: f64 = 0.01;

const PB_COLOR: RGBColor = RGBColor(0x2c, 0xa0, 0x2c);
const RBC_COLOR: RGBColor = RGBColor(0xff, 0x7f, 0x0e);
const CEMPC_COLOR: RGBColor = RGBColor(0xd6, 0x27, 0x28);
const RMPC_COLOR: RGBColor = RGBColor(0x1f, 0x77, 0xb4);
const DDRMPC_COLOR: RGBColor = RGBColor(0x94, 0x67, 0xbd);
const DDRMPC_LEAD_COLOR: RGBColor = RGBColor(0x8c, 0x56, 0x4b);
const DDRMPC_LCS_COLOR: RGBColor = RGBColor(0x17, 0xa0, 0xb0);
const DDRMPC_REG_COLOR: RGBColor = RGBColor(0xbc, 0xbd, 0x22);
const FLOOR_COLOR: RGBColor = RGBColor(0x33, 0x33, 0x33);

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("the embedded font assets/fonts/DejaVuSans.ttf cannot be parsed")]
    Font,
    #[error("drawing {plot}: {message}")]
    Draw { plot: &'static str, message: String },
}

/// One drawn line (or point set) and its legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub color: RGBColor,
    pub stroke_px: u32,
    /// (x, y) in the plot's data coordinates.
    pub points: Vec<(f64, f64)>,
}

/// Fig. 3 in data form: x = days since the month's first local midnight.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig3 {
    pub title: String,
    pub year: i64,
    pub month: u32,
    pub series: Vec<Series>,
}

/// A labelled point of the trade-off plot.
#[derive(Debug, Clone, PartialEq)]
pub struct TradeoffPoint {
    /// Label drawn beside the point (`Ω=3`, `ε=0.10`, `RBC`).
    pub tag: String,
    pub violation_pct: f64,
    pub extra_energy_pct: f64,
}

/// The energy-against-violation plot in data form.
#[derive(Debug, Clone, PartialEq)]
pub struct Tradeoff {
    pub title: String,
    /// In Ω order.
    pub rmpc: Vec<TradeoffPoint>,
    /// From the riskiest to the safest point.
    pub ddrmpc: Vec<TradeoffPoint>,
    /// The `DDRMPC_lead` family (ε points), drawn as a third curve when it ran.
    pub ddrmpc_lead: Vec<TradeoffPoint>,
    /// The `DDRMPC_lcs` family (lead-aware, solar in clear-sky units).
    pub ddrmpc_lcs: Vec<TradeoffPoint>,
    /// The `DDRMPC_reg` family (context-conditioned clear-sky-unit sets).
    pub ddrmpc_reg: Vec<TradeoffPoint>,
    /// RBC, CEMPC, PB (those present) with their colours.
    pub singles: Vec<(TradeoffPoint, RGBColor)>,
}

/// Rendered files of one figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    pub svg: String,
    pub png: Vec<u8>,
}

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

const MONTHS: [&str; 12] = [
    "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
];
const MONTH_NAMES: [&str; 12] = [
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

fn month_title(year: i64, month: u32) -> String {
    format!("{} {year}", MONTH_NAMES[(month as usize - 1) % 12])
}

/// `Jan 8` for day offset `d` from the first of (`year`, `month`).
fn day_label(year: i64, month: u32, d: f64) -> String {
    let (_, m, day) = civil_from_days(days_from_civil(year, month, 1) + d.round() as i64);
    format!("{} {day}", MONTHS[(m as usize - 1) % 12])
}

fn pad_range(lo: f64, hi: f64, frac: f64, min_span: f64) -> (f64, f64) {
    let span = (hi - lo).max(min_span);
    let mid = 0.5 * (lo + hi);
    (mid - 0.5 * span - frac * span, mid + 0.5 * span + frac * span)
}

fn draw_err<E: std::error::Error + Send + Sync>(plot: &'static str) -> impl Fn(DrawingAreaErrorKind<E>) -> PlotError {
    move |e| PlotError::Draw {
        plot,
        message: e.to_string(),
    }
}

/// A linear axis with fixed ticks: `bold` carry labels and grid lines,
/// `light` only faint grid lines (plotters' own f64 axis picks its ticks).
#[derive(Debug, Clone)]
struct TickedAxis {
    lo: f64,
    hi: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Ranged for TickedAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let span_px = (limit.1 - limit.0) as f64;
        if self.hi == self.lo {
            return limit.0 + (span_px / 2.0) as i32;
        }
        // Same rounding as plotters' RangedCoordf64.
        let t = (v - self.lo) / (self.hi - self.lo);
        limit.0 + (span_px * t + 1e-3).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

fn style(s: &Series) -> ShapeStyle {
    s.color.stroke_width(s.stroke_px)
}

/// Legend in its own panel (never over the data): a line or a dot, then the label.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, ShapeStyle, bool)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = (FONT_FAMILY, 17).into_font().color(&BLACK);
    for (k, (label, st, is_point)) in entries.iter().enumerate() {
        let y = 70 + 30 * k as i32;
        if *is_point {
            area.draw(&Circle::new((32, y), 6, st.color.filled()))?;
        } else {
            let sample = ShapeStyle {
                stroke_width: st.stroke_width.max(2),
                ..*st
            };
            area.draw(&PathElement::new(vec![(12, y), (52, y)], sample))?;
        }
        area.draw(&Text::new(label.clone(), (62, y - 9), font.clone()))?;
    }
    Ok(())
}

fn draw_fig3<DB: DrawingBackend>(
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
    let singles = [("RBC", RBC_COLOR), ("CEMPC", CEMPC_COLOR), ("PB", PB_COLOR)]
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
        singles,
    })
}

fn symlog_ticks(x_max: f64) -> (Vec<(f64, String)>, Vec<f64>) {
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

fn draw_tradeoff<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    t: &Tradeoff,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (plot_area, legend_area) = root.split_horizontally(w - LEGEND_W);
    let all: Vec<&TradeoffPoint> = t
        .rmpc
        .iter()
        .chain(&t.ddrmpc)
        .chain(&t.ddrmpc_lead)
        .chain(&t.ddrmpc_lcs)
        .chain(&t.ddrmpc_reg)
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
    let (bold, light) = symlog_ticks(x1);
    let labels = bold.clone();
    let fmt = move |u: &f64| {
        labels
            .iter()
            .find(|(b, _)| (b - u).abs() < 1e-9)
            .map_or_else(String::new, |(_, l)| l.clone())
    };
    let mut chart = ChartBuilder::on(&plot_area)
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
    let tag_font = (FONT_FAMILY, 14).into_font();
    let mut entries = Vec::new();
    for (points, color, label, side, dx) in [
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
    ] {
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
    for (p, color) in &t.singles {
        let c = (symlog_x(p.violation_pct), p.extra_energy_pct);
        chart.draw_series(std::iter::once(
            EmptyElement::at(c)
                + Circle::new((0, 0), 7, color.filled())
                + Text::new(p.tag.clone(), (10, -8), tag_font.clone().color(color)),
        ))?;
        entries.push((p.tag.clone(), color.stroke_width(2), true));
    }
    draw_legend(&legend_area, &entries)?;
    root.present()
}

/// A figure that draws itself on any plotters backend.
trait Figure {
    const NAME: &'static str;
    const SIZE: (u32, u32);
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

impl Figure for Fig3 {
    const NAME: &'static str = "fig3_january";
    const SIZE: (u32, u32) = FIG3_SIZE;
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        draw_fig3(root, self)
    }
}

impl Figure for Tradeoff {
    const NAME: &'static str = "energy_vs_violation";
    const SIZE: (u32, u32) = TRADEOFF_SIZE;
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        draw_tradeoff(root, self)
    }
}

fn render<F: Figure>(fig: &F) -> Result<Rendered, PlotError> {
    let font = font().ok_or(PlotError::Font)?;
    let size = F::SIZE;
    let mut svg = String::new();
    {
        let root = Typeset::new(SVGBackend::with_string(&mut svg, size), font, false).into_drawing_area();
        fig.draw(&root).map_err(draw_err(F::NAME))?;
    }
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = Typeset::new(BitMapBackend::with_buffer(&mut rgb, size), font, true).into_drawing_area();
        fig.draw(&root).map_err(draw_err(F::NAME))?;
    }
    Ok(Rendered {
        svg,
        png: encode_png_rgb(size.0, size.1, &rgb),
    })
}

/// Fig. 3 as SVG and PNG.
pub fn render_fig3(fig: &Fig3) -> Result<Rendered, PlotError> {
    render(fig)
}

/// The trade-off plot as SVG and PNG.
pub fn render_tradeoff(t: &Tradeoff) -> Result<Rendered, PlotError> {
    render(t)
}

/// The figure files (name, bytes) for a finished run, in writing order:
/// `fig3_january.{svg,png}` when a strategy of Fig. 3 ran,
/// `energy_vs_violation.{svg,png}` when PB ran.
pub fn plot_files(
    site: &str,
    hours_utc: &[i64],
    trajectories: &[Trajectory],
    metrics: &[StrategyMetrics],
    schedule: &Schedule,
) -> Result<Vec<(&'static str, Vec<u8>)>, PlotError> {
    let mut files = Vec::new();
    if let Some(fig) = fig3_data(site, hours_utc, trajectories, metrics, schedule) {
        let r = render_fig3(&fig)?;
        files.push(("fig3_january.svg", r.svg.into_bytes()));
        files.push(("fig3_january.png", r.png));
    }
    if let Some(t) = tradeoff_data(site, metrics) {
        let r = render_tradeoff(&t)?;
        files.push(("energy_vs_violation.svg", r.svg.into_bytes()));
        files.push(("energy_vs_violation.png", r.png));
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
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
            crate::observations::write_file_atomic(&path, bytes).unwrap();
            assert_eq!(&std::fs::read(&path).unwrap(), bytes, "{name}");
        }
        // Without PB only Fig. 3; without any of its strategies nothing.
        let no_pb: Vec<StrategyMetrics> = metrics.iter().filter(|m| m.name != "PB").cloned().collect();
        let files = plot_files("X", &hours, &trajs, &no_pb, &schedule).unwrap();
        assert_eq!(files.len(), 2);
        let none = plot_files("X", &hours, &trajs[3..4], &no_pb[..0], &schedule).unwrap();
        assert!(none.is_empty());
    }
}
