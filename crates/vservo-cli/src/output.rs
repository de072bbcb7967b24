//! Files a scenario writes beside its charts: CSV tables, and camera views with what the
//! tracker saw drawn on them (support, crosses), alone or side by side in a strip.

use std::path::Path;

use vservo::detection::SupportMask;
use vservo::image::GrayImage;

use crate::error::{CliError, CliResult};

/// Writes rows as CSV, columns in the given order (NaN written as `nan`).
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<f64>]) -> CliResult<()> {
    let mut out = header.join(",");
    out.push('\n');
    for row in rows {
        let cells: Vec<String> =
            row.iter().map(|v| if v.is_nan() { "nan".into() } else { format!("{v}") }).collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| CliError::io(path, e))
}

/// An RGB view of a gray image `(w, h, rgb)`, pixels of `support` (if any) tinted green.
pub fn view_with_support(image: &GrayImage, support: Option<&SupportMask>) -> (u32, u32, Vec<u8>) {
    let (w, h) = image.dimensions();
    let mut rgb = Vec::with_capacity(w * h * 3);
    for v in 0..h {
        for u in 0..w {
            let g = image.at(u, v);
            if support.is_some_and(|m| m.at(u, v)) {
                rgb.extend_from_slice(&[g / 2, g / 2 + 100, g / 2]);
            } else {
                rgb.extend_from_slice(&[g, g, g]);
            }
        }
    }
    (w as u32, h as u32, rgb)
}

/// A 9-pixel cross at `(u, v)`.
pub fn draw_cross(rgb: &mut [u8], w: usize, h: usize, u: f64, v: f64, colour: [u8; 3]) {
    for (x, y) in cross_pixels(w, h, u, v) {
        let i = (y * w + x) * 3;
        rgb[i..i + 3].copy_from_slice(&colour);
    }
}

/// The pixels `(column, row)` of a 9-pixel cross at `(u, v)` inside a `w × h` image, in
/// drawing order.
pub fn cross_pixels(w: usize, h: usize, u: f64, v: f64) -> impl Iterator<Item = (usize, usize)> {
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    (-4i64..=4)
        .flat_map(move |d| [(cu + d, cv), (cu, cv + d)])
        .filter(move |&(x, y)| x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h)
        .map(|(x, y)| (x as usize, y as usize))
}

/// Frames `(iteration, w, h, rgb)` of one size side by side into one RGB strip.
pub fn frame_strip(frames: &[(usize, u32, u32, Vec<u8>)]) -> Option<(u32, u32, Vec<u8>)> {
    let (_, w, h, _) = frames.first()?;
    let (w, h) = (*w as usize, *h as usize);
    let gap = 4;
    let total = frames.len() * w + (frames.len() - 1) * gap;
    let mut out = vec![255u8; total * h * 3];
    for (i, (_, _, _, rgb)) in frames.iter().enumerate() {
        let x0 = i * (w + gap);
        for v in 0..h {
            let src = &rgb[v * w * 3..(v + 1) * w * 3];
            out[(v * total + x0) * 3..(v * total + x0 + w) * 3].copy_from_slice(src);
        }
    }
    Some((total as u32, h as u32, out))
}

/// `x` as a JSON number, or `null` where it is not finite (JSON has no NaN or infinity).
pub fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}
