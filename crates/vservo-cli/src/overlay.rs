//! What the annotated videos draw over their frames, as lists of coloured pixels (the
//! [`Mark`]s the video writers take): the support's outline and the tracked centre
//! (`vservo track`, on the input frame), and the same mapped into a virtual view through its
//! homography, with the view's centre and the tracker's state (`vservo eptz`).

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};
use plotters::prelude::*;
use vservo::detection::SupportMask;
use vservo::image::GrayImage;
use vservo::tracking::{TrackState, TrackUpdate};
use vservo_video::y4m::Mark;

use crate::output::cross_pixels;

/// The support's outline.
pub const SUPPORT_COLOUR: [u8; 3] = [40, 230, 40];
/// The tracked centre's cross.
pub const CENTRE_COLOUR: [u8; 3] = [230, 30, 30];
/// The view's centre (where the law steers the tracked centre to): a square around it.
pub const VIEW_CENTRE_COLOUR: [u8; 3] = [40, 140, 255];
/// The state's name.
pub const STATE_COLOUR: [u8; 3] = [255, 220, 0];

/// The outline of a `w × h` mask (row-major): its set pixels with an unset 4-neighbour or on
/// the image's border, row by row.
pub fn outline_pixels(w: usize, h: usize, mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    outline_pixels_into(w, h, mask, |x, y| out.push((x, y)));
    out
}

/// [`outline_pixels`], each pixel given to `each` in the same order.
fn outline_pixels_into(w: usize, h: usize, mask: &[bool], mut each: impl FnMut(usize, usize)) {
    for v in 0..h {
        let row = &mask[v * w..(v + 1) * w];
        // Most rows hold none: passed over in one vectorised pass.
        if !row.iter().fold(false, |a, &b| a | b) {
            continue;
        }
        // Only the row's span from its first to its last set pixel can hold an edge.
        let (Some(first), Some(last)) = (row.iter().position(|&m| m), row.iter().rposition(|&m| m)) else {
            continue;
        };
        for x in first..=last {
            let edge = row[x]
                && (x == 0
                    || v == 0
                    || x + 1 == w
                    || v + 1 == h
                    || !row[x - 1]
                    || !row[x + 1]
                    || !mask[(v - 1) * w + x]
                    || !mask[(v + 1) * w + x]);
            if edge {
                each(x, v);
            }
        }
    }
}

/// The pixels [`annotate`] (`vservo track`) draws over a `w × h` frame, in drawing order: the support's
/// outline (green) while tracking, then the centre (red cross).
pub fn annotation_marks(w: usize, h: usize, support: Option<&SupportMask>, u: &TrackUpdate) -> Vec<Mark> {
    let mut marks = Vec::new();
    annotation_marks_into(&mut marks, w, h, support, u);
    marks
}

/// [`annotation_marks`] into `marks` (cleared first), which keeps its room from frame to frame.
pub fn annotation_marks_into(
    marks: &mut Vec<Mark>,
    w: usize,
    h: usize,
    support: Option<&SupportMask>,
    u: &TrackUpdate,
) {
    marks.clear();
    if let (Some(mask), TrackState::Tracking) = (support, &u.state) {
        outline_pixels_into(w, h, mask.as_slice(), |x, y| marks.push((x, y, SUPPORT_COLOUR)));
    }
    if let Some(c) = u.centre {
        marks.extend(cross_pixels(w, h, c.u, c.v).map(|(x, y)| (x, y, CENTRE_COLOUR)));
    }
}

/// The frame in RGB with the support's outline (green) and the centre (red cross).
pub fn annotate(image: &GrayImage, support: Option<&SupportMask>, u: &TrackUpdate) -> image::RgbImage {
    let (w, h) = image.dimensions();
    let mut rgb = vec![0u8; w * h * 3];
    for (p, &g) in rgb.chunks_exact_mut(3).zip(image.as_slice()) {
        p.copy_from_slice(&[g, g, g]);
    }
    for (x, y, colour) in annotation_marks(w, h, support, u) {
        rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&colour);
    }
    image::RgbImage::from_raw(w as u32, h as u32, rgb).expect("w * h * 3 bytes")
}

/// `H p` for an input pixel `p`, `None` behind the view.
fn project(h: &Matrix3<f64>, u: f64, v: f64) -> Option<(f64, f64)> {
    let q = h * Vector3::new(u, v, 1.0);
    (q.z > 1e-12).then(|| (q.x / q.z, q.y / q.z))
}

/// What `vservo eptz` draws over its view: the support (a mask on the tracker's pyramid
/// level) and the tracked centre mapped into the view by the frame's homography, the view's
/// centre, and the state's name. Keeps the state names' pixels it has drawn.
#[derive(Default)]
pub struct ViewOverlay {
    text: HashMap<String, Vec<(usize, usize)>>,
}

impl ViewOverlay {
    /// The marks over a `view`-sized frame, in drawing order: the support's outline
    /// (green), the view's centre (a blue square 15 px wide around it), `state` in yellow on
    /// black at the top left, then the tracked centre (red cross). `homography` maps input pixels to
    /// view pixels; `level` is the support's pyramid level (pixel `x` of it is input pixel
    /// `(x + 1/2) 2^level - 1/2`); `centre` is the tracked centre in input pixels.
    pub fn marks(
        &mut self,
        view: (usize, usize),
        homography: &Matrix3<f64>,
        support: Option<(&SupportMask, usize)>,
        centre: Option<(f64, f64)>,
        state: &str,
    ) -> Vec<Mark> {
        let (w, h) = view;
        let mut marks = Vec::new();
        if let (Some((mask, level)), Some(inverse)) = (support, homography.try_inverse()) {
            let mask_in_view = support_in_view(view, homography, &inverse, mask, level);
            marks
                .extend(outline_pixels(w, h, &mask_in_view).into_iter().map(|(x, y)| (x, y, SUPPORT_COLOUR)));
        }
        let (cu, cv) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
        marks.extend(square_pixels(w, h, cu, cv, 7).map(|(x, y)| (x, y, VIEW_CENTRE_COLOUR)));
        let text = self.text.entry(state.to_string()).or_insert_with(|| text_pixels(state));
        let (tw, th) = text.iter().fold((0, 0), |(a, b), &(x, y)| (a.max(x + 1), b.max(y + 1)));
        // A black box 3 px larger than the text, so it reads on any background.
        for y in 0..(th + 6).min(h) {
            for x in 0..(tw + 6).min(w) {
                marks.push((x, y, [0, 0, 0]));
            }
        }
        marks.extend(
            text.iter()
                .map(|&(x, y)| (x + 3, y + 3))
                .filter(|&(x, y)| x < w && y < h)
                .map(|(x, y)| (x, y, STATE_COLOUR)),
        );
        // Last: the tracked centre is never hidden.
        if let Some((u, v)) = centre.and_then(|(u, v)| project(homography, u, v)) {
            marks.extend(cross_pixels(w, h, u, v).map(|(x, y)| (x, y, CENTRE_COLOUR)));
        }
        marks
    }
}

/// The pixels of the outline of a square `2 r + 1` pixels wide centred at `(u, v)`, inside
/// a `w × h` image.
fn square_pixels(w: usize, h: usize, u: f64, v: f64, r: i64) -> impl Iterator<Item = (usize, usize)> {
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    (-r..=r)
        .flat_map(move |d| [(cu + d, cv - r), (cu + d, cv + r), (cu - r, cv + d), (cu + r, cv + d)])
        .filter(move |&(x, y)| x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h)
        .map(|(x, y)| (x as usize, y as usize))
}

/// The view's pixels whose input pixel lies on the support (nearest pixel of its level),
/// row-major; only the support's bounding box mapped into the view is looked at.
fn support_in_view(
    (w, h): (usize, usize),
    homography: &Matrix3<f64>,
    inverse: &Matrix3<f64>,
    mask: &SupportMask,
    level: usize,
) -> Vec<bool> {
    let mut out = vec![false; w * h];
    let (mw, mh) = mask.dimensions();
    let data = mask.as_slice();
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, _) in data.iter().enumerate().filter(|(_, &m)| m) {
        let (x, y) = (i % mw, i / mw);
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    if x0 == usize::MAX {
        return out;
    }
    let scale = f64::from(1u32 << level.min(16));
    let to_input = |x: f64| (x + 0.5) * scale - 0.5;
    // The box's corners in the view (a pixel's half-width beyond them), or the whole view
    // when one is behind it.
    let corners = [(x0 as f64 - 0.5, y0 as f64 - 0.5), (x1 as f64 + 0.5, y0 as f64 - 0.5)]
        .into_iter()
        .chain([(x0 as f64 - 0.5, y1 as f64 + 0.5), (x1 as f64 + 0.5, y1 as f64 + 0.5)])
        .map(|(x, y)| project(homography, to_input(x), to_input(y)));
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    let mut whole = false;
    for c in corners {
        match c {
            Some((u, v)) => (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v)),
            None => whole = true,
        }
    }
    let (u0, u1, v0, v1) = if whole {
        (0, w, 0, h)
    } else {
        let clip = |a: f64, n: usize| a.clamp(0.0, n as f64) as usize;
        (clip(u0.floor(), w), clip(u1.ceil() + 1.0, w), clip(v0.floor(), h), clip(v1.ceil() + 1.0, h))
    };
    for v in v0..v1 {
        for u in u0..u1 {
            let Some((iu, iv)) = project(inverse, u as f64, v as f64) else { continue };
            let (x, y) = (((iu + 0.5) / scale - 0.5).round(), ((iv + 0.5) / scale - 0.5).round());
            if x >= 0.0 && y >= 0.0 && (x as usize) < mw && (y as usize) < mh {
                out[v * w + u] = data[y as usize * mw + x as usize];
            }
        }
    }
    out
}

/// The pixels of `text` drawn 20 px high in the report's font (antialiased, kept where more
/// than half covered), moved to start at `(0, 0)`.
fn text_pixels(text: &str) -> Vec<(usize, usize)> {
    crate::plot::register_font();
    let (w, h) = (14 * text.chars().count().max(1) + 16, 32);
    let mut rgb = vec![255u8; w * h * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w as u32, h as u32)).into_drawing_area();
        let style = TextStyle::from(("sans-serif", 20).into_font()).color(&BLACK);
        // Drawing into memory fails only on a font error: then the state shows as no text.
        // Drawn off the buffer's edges, so that no glyph is cut.
        let _ = root.draw_text(text, &style, (4, 4));
        let _ = root.present();
    }
    let pixels: Vec<(usize, usize)> =
        (0..w * h).filter(|&i| rgb[3 * i] < 128).map(|i| (i % w, i / w)).collect();
    let x0 = pixels.iter().map(|p| p.0).min().unwrap_or(0);
    let y0 = pixels.iter().map(|p| p.1).min().unwrap_or(0);
    pixels.into_iter().map(|(x, y)| (x - x0, y - y0)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outline_of_a_square_is_its_border() {
        let (w, h) = (8, 6);
        let mask: Vec<bool> =
            (0..w * h).map(|i| (2..6).contains(&(i % w)) && (1..5).contains(&(i / w))).collect();
        let outline = outline_pixels(w, h, &mask);
        // A 4 × 4 square: 12 border pixels, the 2 × 2 inside left out.
        assert_eq!(outline.len(), 12);
        assert!(!outline.contains(&(3, 2)) && outline.contains(&(2, 1)) && outline.contains(&(5, 4)));
    }

    #[test]
    fn view_marks_map_the_support_and_centre_through_the_homography() {
        // A view that is the input shifted by (+10, +5) pixels; the support on level 1.
        let h = Matrix3::new(1.0, 0.0, 10.0, 0.0, 1.0, 5.0, 0.0, 0.0, 1.0);
        // Level-1 pixels 10..20 (each two input pixels wide) are input pixels 20..40, view
        // columns 30..50 and rows 25..45.
        let mask = SupportMask::from_fn(40, 30, |x, y| (10..20).contains(&x) && (10..20).contains(&y));
        let mut overlay = ViewOverlay::default();
        let marks = overlay.marks((80, 60), &h, Some((&mask, 1)), Some((30.0, 25.0)), "tracking");
        let at = |x: usize, y: usize| marks.iter().rev().find(|m| (m.0, m.1) == (x, y)).map(|m| m.2);
        // The centre (30, 25) lands at (40, 30); the cross's arms 4 px each way.
        for d in 0..=4 {
            assert_eq!(at(40 + d, 30), Some(CENTRE_COLOUR));
            assert_eq!(at(40, 30 - d), Some(CENTRE_COLOUR));
        }
        // The outline: its left edge at view column 30, its right at 49, its top at row 25.
        assert_eq!(at(30, 40), Some(SUPPORT_COLOUR));
        assert_eq!(at(29, 40), None);
        assert_eq!(at(49, 40), Some(SUPPORT_COLOUR));
        assert_eq!(at(50, 40), None);
        assert_eq!(at(45, 25), Some(SUPPORT_COLOUR));
        assert_eq!(at(35, 40), None, "inside the support");
        // The view's centre (39.5, 29.5) rounds to (40, 30): the square 7 px around it.
        assert_eq!(at(33, 32), Some(VIEW_CENTRE_COLOUR));
        assert_eq!(at(47, 23), Some(VIEW_CENTRE_COLOUR));
        // The state: yellow pixels in the top-left box.
        assert!(marks.iter().any(|m| m.2 == STATE_COLOUR && m.0 < 120 && m.1 < 30));
    }
}
