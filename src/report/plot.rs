//! Draws a [`Figure`] with plotters: PNG (text rasterised from the embedded font) and SVG (text as
//! `<text>` elements). Panels in a grid: one column up to three panels, two beyond.

use super::figure::{Figure, Panel, Series};
use super::font::{self, FAMILY};
use super::{write_file, WriteError};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const TITLE_HEIGHT: u32 = 44;
const PANEL_HEIGHT: u32 = 320;
const PANEL_WIDTH: u32 = 640;

/// Pixel size of the drawing of `fig`.
pub fn size(fig: &Figure) -> (u32, u32) {
    let cols = columns(fig);
    let rows = fig.panels.len().div_ceil(cols as usize).max(1) as u32;
    (cols * PANEL_WIDTH, TITLE_HEIGHT + rows * PANEL_HEIGHT)
}

fn columns(fig: &Figure) -> u32 {
    if fig.panels.len() > 3 {
        2
    } else {
        1
    }
}

/// A plotters error, as text (its type depends on the backend).
#[derive(Debug)]
pub struct DrawError(pub String);

/// Draws `fig` on any plotters backend. `text: false` draws every text fully transparent (the
/// same picture without its text: the tests' reference).
pub fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
    text: bool,
) -> Result<(), DrawError> {
    font::register().map_err(DrawError)?;
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| DrawError(e.to_string());
    let ink = if text {
        BLACK.to_rgba()
    } else {
        BLACK.mix(0.0)
    };
    root.fill(&WHITE).map_err(e)?;
    let (w, _) = root.dim_in_pixel();
    let (head, body) = root.split_vertically(TITLE_HEIGHT);
    head.draw_text(
        &fig.title,
        &TextStyle::from((FAMILY, 22).into_font()).color(&ink).pos(
            plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ),
        ),
        (w as i32 / 2, TITLE_HEIGHT as i32 / 2),
    )
    .map_err(e)?;
    let cols = columns(fig) as usize;
    let rows = fig.panels.len().div_ceil(cols).max(1);
    let areas = body.split_evenly((rows, cols));
    for (p, area) in fig.panels.iter().zip(areas.iter()) {
        panel(area, p, ink).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// `(lo, hi)` of finite values, padded by 5 % (a flat or empty series gets a unit range).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        return (lo - 0.5 * (1.0 + lo.abs()), hi + 0.5 * (1.0 + hi.abs()));
    }
    let pad = (hi - lo) * 0.05;
    (lo - pad, hi + pad)
}

/// The points drawn for `s`: stairs expanded (each value held to the next sample, the last for
/// one more interval), values mapped to log10 on a log axis.
fn points(s: &Series, log_y: bool) -> Vec<(f64, f64)> {
    let y = |v: f64| if log_y { v.log10() } else { v };
    if !s.stairs {
        return s.x.iter().zip(&s.y).map(|(&x, &v)| (x, y(v))).collect();
    }
    let mut out = Vec::with_capacity(2 * s.x.len());
    for (k, (&x, &v)) in s.x.iter().zip(&s.y).enumerate() {
        let next = match (s.x.get(k + 1), k) {
            (Some(&n), _) => n,
            (None, 0) => x,
            (None, _) => x + (x - s.x[k - 1]),
        };
        out.push((x, y(v)));
        out.push((next, y(v)));
    }
    out
}

/// A tick label: 4 significant digits, exponent form for very small or large magnitudes.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let digits = (3 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

fn colour(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    ink: RGBAColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let drawn: Vec<Vec<(f64, f64)>> = p.series.iter().map(|s| points(s, p.log_y)).collect();
    let line_y = |v: f64| if p.log_y { v.log10() } else { v };
    let (x0, x1) = range(drawn.iter().flatten().map(|q| q.0));
    let (x0, x1) = if p.path { (x0, x1) } else { (x0.max(0.0), x1) };
    let (y0, y1) = range(
        drawn
            .iter()
            .flatten()
            .map(|q| q.1)
            .chain(p.lines.iter().map(|l| line_y(l.value))),
    );
    let text = |size: u32| TextStyle::from((FAMILY, size).into_font()).color(&ink);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, text(16))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let log_fmt = |v: &f64| format!("{:.0e}", 10f64.powf(*v));
    let lin_fmt = |v: &f64| tick(*v);
    let fmt: &dyn Fn(&f64) -> String = if p.log_y { &log_fmt } else { &lin_fmt };
    chart
        .configure_mesh()
        .x_desc(match &p.note {
            Some(n) => format!("{}    [{n}]", p.x_label),
            None => p.x_label.clone(),
        })
        .y_desc(p.y_label.as_str())
        .label_style(text(12))
        .axis_desc_style(text(13))
        .x_label_formatter(&lin_fmt)
        .y_label_formatter(fmt)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    let mut labelled: Vec<&str> = Vec::new();
    for l in &p.lines {
        let c = colour(l.colour);
        let v = line_y(l.value);
        let s = chart.draw_series(LineSeries::new([(x0, v), (x1, v)], c.stroke_width(2)))?;
        if !labelled.contains(&l.label.as_str()) {
            labelled.push(&l.label);
            s.label(l.label.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
        }
    }
    for (s, pts) in p.series.iter().zip(drawn) {
        let c = colour(s.colour);
        let width = if s.colour == super::figure::REFERENCE {
            1
        } else {
            2
        };
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(width)))?
            .label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .label_font(text(12))
        .draw()?;
    Ok(())
}

/// A picture drawn on any plotters backend: a [`Figure`], or heat maps
/// ([`super::heatmap::HeatMaps`]).
pub trait Drawable {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws on `root`; `text: false` draws every text transparent.
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        text: bool,
    ) -> Result<(), DrawError>;
}

impl Drawable for Figure {
    fn size(&self) -> (u32, u32) {
        size(self)
    }
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        text: bool,
    ) -> Result<(), DrawError> {
        draw(root, self, text)
    }
}

/// The RGB pixels of `fig` drawn in memory (`text` as in [`draw`]), with their size.
pub fn rgb(fig: &impl Drawable, text: bool) -> Result<(u32, u32, Vec<u8>), DrawError> {
    let (w, h) = fig.size();
    let mut buf = vec![0u8; (w * h * 3) as usize];
    fig.draw_on(
        BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
        text,
    )?;
    Ok((w, h, buf))
}

/// The SVG text of `fig`.
pub fn svg(fig: &impl Drawable) -> Result<String, DrawError> {
    let mut out = String::new();
    fig.draw_on(
        SVGBackend::with_string(&mut out, fig.size()).into_drawing_area(),
        true,
    )?;
    Ok(out)
}

/// Writes `<stem>.png` and `<stem>.svg` of `fig` into `dir` (atomically).
pub fn write(dir: &Path, stem: &str, fig: &impl Drawable) -> Result<(), WriteError> {
    let failed = |name: String, e: DrawError| WriteError::Encode {
        path: dir.join(name),
        message: format!("cannot draw: {}", e.0),
    };
    let png = format!("{stem}.png");
    let tmp = dir.join(format!(".{stem}.{}.tmp.png", std::process::id()));
    std::fs::create_dir_all(dir).map_err(|source| WriteError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    fig.draw_on(
        BitMapBackend::new(&tmp, fig.size()).into_drawing_area(),
        true,
    )
    .map_err(|e| failed(png.clone(), e))?;
    std::fs::rename(&tmp, dir.join(&png)).map_err(|source| WriteError::Io {
        path: dir.join(&png),
        source,
    })?;
    let svg_name = format!("{stem}.svg");
    let text = svg(fig).map_err(|e| failed(svg_name.clone(), e))?;
    write_file(&dir.join(svg_name), text.as_bytes())
}
