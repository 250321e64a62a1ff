//! The plots' one font, DejaVu Sans (assets/fonts/, Bitstream Vera licence beside it), embedded
//! in the binary and registered with plotters once, so that text renders on a machine with no
//! fonts installed.

use std::sync::OnceLock;

/// The family name the plots ask for (SVG `font-family`, and the embedded font's key).
pub const FAMILY: &str = "sans-serif";

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font under [`FAMILY`] (once per process). An error means the
/// embedded file is not a font, which the tests catch.
pub fn register() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, FONT)
            .map_err(|_| "the embedded DejaVu Sans is not a readable font".to_string())
    })
    .clone()
}
