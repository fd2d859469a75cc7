//! The one font of every figure: DejaVu Sans, embedded in the binary (`fonts/DejaVuSans.ttf`,
//! license in `fonts/LICENSE-DejaVu.txt`) and handed to plotters' ab_glyph renderer, so text
//! is drawn without fontconfig, freetype or any font installed on the machine. SVG files
//! name the family ("sans-serif") and leave the glyphs to the viewer.

use plotters::style::{FontStyle, IntoFont};
use std::sync::OnceLock;

/// The family name every figure asks for.
pub const FAMILY: &str = "sans-serif";

static DEJAVU_SANS: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// The embedded font could not be parsed (a corrupt build).
#[derive(Debug, Clone, Copy, thiserror::Error)]
#[error("the embedded font (DejaVu Sans) cannot be loaded")]
pub struct FontError;

/// Registers the embedded font with plotters (once per process).
pub fn ensure() -> Result<(), FontError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(FontError)
    }
}

/// Width in pixels of `text` at `size` px (0 if the font is not available).
pub fn text_width(text: &str, size: u32) -> u32 {
    if ensure().is_err() {
        return 0;
    }
    (FAMILY, size).into_font().box_size(text).map_or(0, |b| b.0)
}
