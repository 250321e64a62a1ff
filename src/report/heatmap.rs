//! Heat maps of a value over two swept keys, as plain data (drawn by [`draw`] with plotters for
//! PNG and SVG, and by report.js as a table of coloured cells): one map per controller, side by
//! side, on one colour scale so that the maps compare.

use super::font::{self, FAMILY};
use super::plot::{DrawError, Drawable};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;

/// One map: the value at (x[i], y[j]) is `z[j][i]` (none: the run failed).
#[derive(Debug, Clone, Serialize)]
pub struct HeatMap {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x: Vec<String>,
    pub y: Vec<String>,
    pub z: Vec<Vec<Option<f64>>>,
    /// Colour of each cell (grey for a failed run).
    pub colours: Vec<Vec<[u8; 3]>>,
    /// Link of each cell (the case's run folder report), relative to the page.
    pub links: Vec<Vec<Option<String>>>,
    /// What the colours mean: the value's name and its scale.
    pub scale: String,
}

/// Colour of a failed cell.
pub const FAILED: [u8; 3] = [190, 190, 190];

/// Stops of the colour scale, low to high (viridis).
const STOPS: [[f64; 3]; 5] = [
    [68.0, 1.0, 84.0],
    [59.0, 82.0, 139.0],
    [33.0, 145.0, 140.0],
    [94.0, 201.0, 98.0],
    [253.0, 231.0, 37.0],
];

/// A colour scale over values: linear, or log10 when the values are positive and span more than
/// a factor of 20.
#[derive(Debug, Clone, Copy)]
pub struct Scale {
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
}

impl Scale {
    /// The scale of the finite values given (a unit range when there are none).
    pub fn of(values: impl Iterator<Item = f64>) -> Scale {
        let (lo, hi) = values
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            return Scale {
                lo: 0.0,
                hi: 1.0,
                log: false,
            };
        }
        Scale {
            lo,
            hi,
            log: lo > 0.0 && hi / lo > 20.0,
        }
    }

    /// The colour of `v`.
    pub fn colour(&self, v: f64) -> [u8; 3] {
        let t = |x: f64| if self.log { x.log10() } else { x };
        let span = t(self.hi) - t(self.lo);
        let f = if span > 0.0 {
            ((t(v) - t(self.lo)) / span).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let pos = f * (STOPS.len() - 1) as f64;
        let k = (pos.floor() as usize).min(STOPS.len() - 2);
        let w = pos - k as f64;
        let mut out = [0u8; 3];
        for (c, slot) in out.iter_mut().enumerate() {
            *slot = (STOPS[k][c] * (1.0 - w) + STOPS[k + 1][c] * w).round() as u8;
        }
        out
    }

    /// `name: lo (colour) .. hi (colour)` with the kind of scale.
    pub fn describe(&self, name: &str) -> String {
        format!(
            "{name}: {:.3e} (dark purple) to {:.3e} (yellow), {} colour scale; grey: no value (the run failed)",
            self.lo,
            self.hi,
            if self.log { "log" } else { "linear" }
        )
    }
}

const TITLE: u32 = 44;
const MAP: u32 = 520;

/// Draws `maps` side by side under `title` (`text: false`: every text transparent).
pub fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    maps: &[HeatMap],
    text: bool,
) -> Result<(), DrawError> {
    font::register().map_err(DrawError)?;
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| DrawError(e.to_string());
    let ink = if text {
        BLACK.to_rgba()
    } else {
        BLACK.mix(0.0)
    };
    let style = |size: u32| TextStyle::from((FAMILY, size).into_font()).color(&ink);
    root.fill(&WHITE).map_err(e)?;
    let (_, h) = root.dim_in_pixel();
    let (head, body) = root.split_vertically(TITLE);
    head.draw_text(title, &style(20), (12, 12)).map_err(e)?;
    let scale = maps.first().map(|m| m.scale.clone()).unwrap_or_default();
    let (body, foot) = body.split_vertically(h - TITLE - 28);
    foot.draw_text(&scale, &style(13), (12, 6)).map_err(e)?;
    let areas = body.split_evenly((1, maps.len().max(1)));
    for (m, area) in maps.iter().zip(areas.iter()) {
        map(area, m, &style).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

fn map<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    m: &HeatMap,
    style: &dyn Fn(u32) -> TextStyle<'a>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (nx, ny) = (m.x.len().max(1) as i32, m.y.len().max(1) as i32);
    let mut chart = ChartBuilder::on(area)
        .caption(&m.title, style(16))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d((0..nx).into_segmented(), (0..ny).into_segmented())?;
    // A label at the centre of each cell.
    let tick = |labels: &[String], v: &SegmentValue<i32>| match v {
        SegmentValue::CenterOf(i) => labels.get(*i as usize).cloned().unwrap_or_default(),
        _ => String::new(),
    };
    let xf = |v: &SegmentValue<i32>| tick(&m.x, v);
    let yf = |v: &SegmentValue<i32>| tick(&m.y, v);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx as usize + 1)
        .y_labels(ny as usize + 1)
        .x_desc(m.x_label.as_str())
        .y_desc(m.y_label.as_str())
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style(style(11))
        .axis_desc_style(style(13))
        .draw()?;
    for (j, row) in m.colours.iter().enumerate() {
        for (i, c) in row.iter().enumerate() {
            let (x, y) = (i as i32, j as i32);
            chart.draw_series(std::iter::once(Rectangle::new(
                [
                    (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                    (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                ],
                RGBColor(c[0], c[1], c[2]).filled(),
            )))?;
        }
    }
    Ok(())
}

/// Maps drawn side by side under a title, with their colour scale below.
#[derive(Debug, Clone, Serialize)]
pub struct HeatMaps {
    pub title: String,
    pub maps: Vec<HeatMap>,
}

impl Drawable for HeatMaps {
    fn size(&self) -> (u32, u32) {
        (self.maps.len().max(1) as u32 * MAP, TITLE + MAP + 28)
    }
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        text: bool,
    ) -> Result<(), DrawError> {
        draw(root, &self.title, &self.maps, text)
    }
}
