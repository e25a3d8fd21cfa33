//! Text for the plots from the embedded DejaVu Sans, without system fonts:
//! [`Typeset`] wraps a plotters backend, measures every string with the
//! font's advances and kerning (so SVG and PNG lay out alike) and, on a
//! raster backend, draws the glyphs itself with ab_glyph's anti-aliased
//! coverage. Everything else passes through to the wrapped backend.
//!
//! Size convention: plotters' text size s is the line height; the SVG
//! backend writes `font-size = s / 1.24`, so the em here is s / 1.24 px too.

use std::sync::OnceLock;

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use plotters::prelude::DrawingBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind};

/// DejaVu Sans 2.37, Bitstream Vera licence (`train/assets/fonts/LICENSE-DejaVu.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Ratio of plotters' text size to the em, as its SVG backend uses.
const SIZE_PER_EM: f64 = 1.24;

/// The embedded font, `None` if it does not parse.
pub fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(DEJAVU_SANS).ok()).as_ref()
}

/// ab_glyph's scale (ascent − descent in px) for plotters' text size.
fn px_scale(font: &FontRef<'static>, size: f64) -> PxScale {
    let em_px = (size / SIZE_PER_EM) as f32;
    let units_per_em = font.units_per_em().unwrap_or(2048.0);
    PxScale::from(em_px * font.height_unscaled() / units_per_em)
}

/// Width and height [px] of `text` at plotters size `size`: advances with kerning, ascent − descent.
pub fn text_size(font: &FontRef<'static>, size: f64, text: &str) -> (u32, u32) {
    let f = font.as_scaled(px_scale(font, size));
    let mut width = 0.0f32;
    let mut prev = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            width += f.kern(p, id);
        }
        width += f.h_advance(id);
        prev = Some(id);
    }
    (width.ceil().max(0.0) as u32, f.height().ceil() as u32)
}

/// A backend whose text comes from the embedded font.
pub struct Typeset<B> {
    inner: B,
    font: &'static FontRef<'static>,
    /// Draw glyphs as pixels (bitmaps); else hand the string to the backend (SVG text).
    raster: bool,
}

impl<B: DrawingBackend> Typeset<B> {
    pub fn new(inner: B, font: &'static FontRef<'static>, raster: bool) -> Typeset<B> {
        Typeset { inner, font, raster }
    }

    fn raster_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        let color = style.color();
        let (w, h) = text_size(self.font, style.size(), text);
        let (w, h) = (w as i32, h as i32);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Center => -w / 2,
            HPos::Right => -w,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -h / 2,
            VPos::Bottom => -h,
        };
        let scale = px_scale(self.font, style.size());
        let f = self.font.as_scaled(scale);
        let ascent = f.ascent();
        let trans = style.transform();
        let (bw, bh) = self.inner.get_size();
        let mut caret = 0.0f32;
        let mut prev = None;
        let mut pixels: Vec<(i32, i32, f32)> = Vec::new();
        for c in text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                caret += f.kern(p, id);
            }
            prev = Some(id);
            let glyph = id.with_scale_and_position(scale, point(caret, ascent));
            caret += f.h_advance(id);
            let Some(outline) = self.font.outline_glyph(glyph) else {
                continue;
            };
            let b = outline.px_bounds();
            outline.draw(|x, y, coverage| {
                pixels.push((b.min.x as i32 + x as i32, b.min.y as i32 + y as i32, coverage));
            });
        }
        for (x, y, coverage) in pixels {
            if coverage <= 0.0 {
                continue;
            }
            let (x, y) = trans.transform(x + dx, y + dy);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && y >= 0 && (x as u32) < bw && (y as u32) < bh {
                let c = BackendColor {
                    alpha: color.alpha * f64::from(coverage.min(1.0)),
                    rgb: color.rgb,
                };
                self.inner.draw_pixel((x, y), c)?;
            }
        }
        Ok(())
    }
}

impl<B: DrawingBackend> DrawingBackend for Typeset<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if style.color().alpha == 0.0 {
            return Ok(());
        }
        if self.raster {
            self.raster_text(text, style, pos)
        } else {
            self.inner.draw_text(text, style, pos)
        }
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        Ok(text_size(self.font, style.size(), text))
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, size, src)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_with_the_font_advances() {
        let font = font().expect("the embedded font parses");
        // DejaVu Sans: units per em 2048; ascent − descent = 1901 + 483 = 2384 units.
        assert_eq!(font.units_per_em(), Some(2048.0));
        assert!((font.height_unscaled() - 2384.0).abs() < 1.0);
        // Size 24.8 → em 20 px: "0" advances 1303 units = 12.72 px, height 2384 units = 23.3 px.
        assert_eq!(text_size(font, 24.8, "0"), (13, 24));
        assert_eq!(text_size(font, 24.8, "00"), (26, 24));
        assert_eq!(text_size(font, 24.8, ""), (0, 24));
        // The glyphs the labels use exist (a missing glyph maps to id 0).
        for c in "°Ωε…−·×".chars() {
            assert_ne!(font.glyph_id(c).0, 0, "{c}");
        }
    }
}
