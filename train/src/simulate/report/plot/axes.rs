//! What both figures draw with: padded ranges, a ticked axis, line styles
//! and the legend.

use super::*;

pub(super) fn pad_range(lo: f64, hi: f64, frac: f64, min_span: f64) -> (f64, f64) {
    let span = (hi - lo).max(min_span);
    let mid = 0.5 * (lo + hi);
    (mid - 0.5 * span - frac * span, mid + 0.5 * span + frac * span)
}

pub(super) fn draw_err<E: std::error::Error + Send + Sync>(
    plot: &'static str,
) -> impl Fn(DrawingAreaErrorKind<E>) -> PlotError {
    move |e| PlotError::Draw {
        plot,
        message: e.to_string(),
    }
}

/// A linear axis with fixed ticks: `bold` carry labels and grid lines,
/// `light` only faint grid lines (plotters' own f64 axis picks its ticks).
#[derive(Debug, Clone)]
pub(super) struct TickedAxis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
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

pub(super) fn style(s: &Series) -> ShapeStyle {
    s.color.stroke_width(s.stroke_px)
}

/// Legend in its own panel (never over the data): a line or a dot, then the label.
pub(super) fn draw_legend<DB: DrawingBackend>(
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
