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
const LOOP_COLOR: RGBColor = RGBColor(0xe3, 0x77, 0xc2);
const PB_SUB_COLOR: RGBColor = RGBColor(0x7f, 0x7f, 0x7f);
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
    /// The climate computer's margin sweep (`LOOP_m<margin>`), from the
    /// riskiest to the safest.
    pub loop_sweep: Vec<TradeoffPoint>,
    /// RBC, CEMPC, PB (those present) with their colours.
    pub singles: Vec<(TradeoffPoint, RGBColor)>,
}

/// Rendered files of one figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    pub svg: String,
    pub png: Vec<u8>,
}

mod axes;
mod fig3;
mod tradeoff;

use axes::*;
use fig3::*;
pub use fig3::{fig3_data, representative_rmpc};
use tradeoff::*;
pub use tradeoff::{symlog_x, tradeoff_data};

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
mod tests;
