//! Figures: line charts written as PNG and SVG, with an embedded font so that no system font
//! library is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::{CliError, CliResult};

static FONT: Once = Once::new();

/// Registers the embedded font (Ubuntu Light, from `epaint_default_fonts`) as plotters'
/// "sans-serif"; idempotent.
pub fn register_font() {
    FONT.call_once(|| {
        // The font is a valid TTF shipped inside the crate, so registration cannot fail.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// The points `(x, y)`.
    pub points: Vec<(f64, f64)>,
    /// Dashed (for estimates beside the truth, say).
    pub dashed: bool,
}

impl Series {
    /// A solid line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, dashed: false }
    }
    /// A dashed line.
    pub fn dashed(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, dashed: true }
    }
}

/// A chart's title and axis labels.
#[derive(Debug, Clone)]
pub struct Chart<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Label of the x axis.
    pub x_label: &'a str,
    /// Label of the y axis.
    pub y_label: &'a str,
    /// Keep the same scale on both axes (image-plane paths).
    pub equal_axes: bool,
    /// Flip the y axis so that it grows downwards (image rows).
    pub y_down: bool,
}

/// The palette, colour-blind friendly (Okabe-Ito).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

const SIZE: (u32, u32) = (800, 500);

fn bounds(series: &[Series], equal: bool) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    let pad = |r: (f64, f64)| {
        if !r.0.is_finite() {
            return (0.0, 1.0);
        }
        let span = (r.1 - r.0).max(1e-12 * r.0.abs().max(1.0)).max(1e-12);
        (r.0 - 0.05 * span, r.1 + 0.05 * span)
    };
    let (mut xr, mut yr) = (pad(xr), pad(yr));
    if equal {
        let aspect = f64::from(SIZE.0 - 90) / f64::from(SIZE.1 - 90);
        let (wx, wy) = (xr.1 - xr.0, yr.1 - yr.0);
        if wx / wy < aspect {
            let grow = (wy * aspect - wx) / 2.0;
            xr = (xr.0 - grow, xr.1 + grow);
        } else {
            let grow = (wx / aspect - wy) / 2.0;
            yr = (yr.0 - grow, yr.1 + grow);
        }
    }
    (xr, yr)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    chart: &Chart,
    series: &[Series],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let ((x0, x1), (y0, y1)) = bounds(series, chart.equal_axes);
    let (ya, yb) = if chart.y_down { (y1, y0) } else { (y0, y1) };
    let mut ctx = ChartBuilder::on(&root)
        .caption(chart.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, ya..yb)
        .map_err(|e| e.to_string())?;
    ctx.configure_mesh()
        .x_desc(chart.x_label)
        .y_desc(chart.y_label)
        .label_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        let pts: Vec<(f64, f64)> =
            s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        let anno = if s.dashed {
            ctx.draw_series(DashedLineSeries::new(pts, 6, 4, style)).map_err(|e| e.to_string())?
        } else {
            ctx.draw_series(LineSeries::new(pts, style)).map_err(|e| e.to_string())?
        };
        anno.label(s.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
    }
    if series.iter().any(|s| !s.label.is_empty()) {
        ctx.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws a line chart into `dir/stem.png` and `dir/stem.svg`; returns the PNG's path.
pub fn line_chart(dir: &Path, stem: &str, chart: &Chart, series: &[Series]) -> CliResult<PathBuf> {
    register_font();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let mut buffer = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
        draw(root, chart, series).map_err(|e| CliError::Run(format!("drawing {stem}: {e}")))?;
    }
    save_rgb_png(&png, SIZE.0, SIZE.1, buffer)?;
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw(root, chart, series).map_err(|e| CliError::Run(format!("drawing {stem}.svg: {e}")))?;
    }
    Ok(png)
}

/// Writes an RGB8 buffer as a PNG file.
pub fn save_rgb_png(path: &Path, width: u32, height: u32, buffer: Vec<u8>) -> CliResult<()> {
    let img = image::RgbImage::from_raw(width, height, buffer).ok_or_else(|| {
        CliError::Run(format!("{}: buffer size does not match {width}x{height}", path.display()))
    })?;
    img.save(path).map_err(|e| CliError::Run(format!("{}: {e}", path.display())))
}

/// An RGB8 image halved in each direction by 2×2 averaging (odd last rows or columns dropped).
pub fn half_size_rgb(width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    let (hw, hh) = (w / 2, h / 2);
    let mut out = Vec::with_capacity(hw * hh * 3);
    for y in 0..hh {
        for x in 0..hw {
            for c in 0..3 {
                let at = |dx: usize, dy: usize| u16::from(rgb[((2 * y + dy) * w + 2 * x + dx) * 3 + c]);
                out.push(((at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1) + 2) / 4) as u8);
            }
        }
    }
    out
}

/// Writes RGB8 frames (all `width × height`) as an animated GIF, `delay_ms` per frame,
/// looping: the camera views of a run, played in a browser without a script.
pub fn save_rgb_gif(
    path: &Path,
    width: u32,
    height: u32,
    frames: &[Vec<u8>],
    delay_ms: u32,
) -> CliResult<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let fail = |e: image::ImageError| CliError::Run(format!("{}: {e}", path.display()));
    let file = std::fs::File::create(path).map_err(|e| CliError::io(path, e))?;
    // Speed 10 of 30: a fair palette at a few milliseconds a frame.
    let mut encoder = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
    encoder.set_repeat(Repeat::Infinite).map_err(fail)?;
    for rgb in frames {
        let rgba: Vec<u8> = rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
        let buffer = image::RgbaImage::from_raw(width, height, rgba)
            .ok_or_else(|| CliError::Run(format!("{}: frame of the wrong size", path.display())))?;
        let frame = image::Frame::from_parts(buffer, 0, 0, image::Delay::from_numer_denom_ms(delay_ms, 1));
        encoder.encode_frame(frame).map_err(fail)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chart_is_drawn_with_text_and_lines() {
        let dir = std::env::temp_dir().join(format!("vservo-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let chart = Chart {
            title: "test chart",
            x_label: "sample",
            y_label: "value",
            equal_axes: false,
            y_down: false,
        };
        let series = vec![
            Series::line("sin", (0..100).map(|i| (f64::from(i), (f64::from(i) / 10.0).sin())).collect()),
            Series::dashed("cos", (0..100).map(|i| (f64::from(i), (f64::from(i) / 10.0).cos())).collect()),
        ];
        let png = line_chart(&dir, "chart", &chart, &series).unwrap();
        let img = image::open(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        let blue = img.pixels().filter(|p| p.0 == [0, 114, 178]).count();
        assert!(blue > 100, "the first series is drawn ({blue} pixels)");
        let svg = std::fs::read_to_string(dir.join("chart.svg")).unwrap();
        assert!(svg.contains("test chart") && svg.contains("sample"));
        if std::env::var_os("VSERVO_KEEP_TEST_OUTPUT").is_none() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
