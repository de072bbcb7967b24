//! The support: moved from the first frame by the integrated motion or the composed models
//! (transport), grown to the whole object by the evidence of its motion (growth), and the
//! mask and affine-map helpers both use.

use nalgebra::{Matrix2, Vector2};

use crate::camera::{CameraIntrinsics, NormalizedPoint, PixelPoint};
use crate::control::image_motion::rotation_interaction_matrix;
use crate::detection::{mask_bounding_box, SupportMask};
use crate::error::{Error, Result};
use crate::image::{GrayImage, Image};
use crate::motion::MotionModel;

use super::config::{InitialRegion, SupportGrowth, SupportTransport};
use super::evidence::{evidence_row, EvidenceInput};
use super::state::Track;

/// The image motion (pixels over `dt`) of a camera rotation `(ωx, ωy)`, whatever the depth:
/// `ṗ = L(x, y) ω` with the point's rotation interaction matrix.
pub(super) fn rotation_flow(
    camera: &CameraIntrinsics,
    rotation: Vector2<f64>,
    dt: f64,
) -> impl Fn(f64, f64) -> (f64, f64) {
    let (px, py, u0, v0) = (camera.px(), camera.py(), camera.u0(), camera.v0());
    move |u, v| {
        if rotation == Vector2::zeros() {
            return (0.0, 0.0);
        }
        let (x, y) = ((u - u0) / px, (v - v0) / py);
        let l = rotation_interaction_matrix(NormalizedPoint::new(x, y));
        let m = l * rotation * dt;
        (m.x * px, m.y * py)
    }
}

/// The evidence `e_bg - e_obj` (per pixel, before the 3×3 sums) of the pixels of one frame
/// near its support, over the support's dilated bounding box: `forward` compares the current
/// frame with the previous one displaced (`p - d`), otherwise the previous frame with the
/// current one displaced (`p + d`).
pub(super) struct EvidenceField {
    near: SupportMask,
    bbox: [usize; 4],
    diff: Vec<f32>,
}

impl EvidenceField {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        support: &SupportMask,
        support_bbox: Option<[usize; 4]>,
        margin: usize,
        this: &GrayImage,
        other: &GrayImage,
        model: &MotionModel,
        background: &impl Fn(f64, f64) -> (f64, f64),
        forward: bool,
    ) -> Option<Self> {
        // The neighbourhood of the support, in its box grown by the margin.
        let [s0, t0, s1, t1] = support_bbox?;
        let (w, h) = support.dimensions();
        let reach = margin + 1;
        let (u0, v0) = (s0.saturating_sub(reach), t0.saturating_sub(reach));
        let (u1, v1) = ((s1 + reach).min(w - 1), (t1 + reach).min(h - 1));
        let bw = u1 - u0 + 1;
        let crop = Image::from_fn(bw, v1 - v0 + 1, |u, v| support.at(u0 + u, v0 + v));
        let near = crate::detection::dilate_mask(&crop, reach);
        let sign = if forward { -1.0 } else { 1.0 };
        let input = EvidenceInput { this, other, model, sign };
        let mut diff = vec![0f32; bw * (v1 - v0 + 1)];
        // Outside the neighbourhood no evidence is read (its rim's sums take 0 there).
        for (b, row) in diff.chunks_exact_mut(bw).enumerate() {
            evidence_row(&input, background, (u0, v0 + b), near.row(b), row);
        }
        Some(Self { near, bbox: [u0, v0, u1, v1], diff })
    }

    /// `(u, v, Σ3x3 diff / 9)` for every pixel near the support, away from the box's rim.
    pub(super) fn for_each(&self, mut f: impl FnMut(usize, usize, f32)) {
        let [u0, v0, u1, v1] = self.bbox;
        let bw = u1 - u0 + 1;
        let mut sums = vec![0f32; bw.saturating_sub(2)];
        for v in (v0 + 1)..v1 {
            let b = v - v0;
            box_means(&self.diff[(b - 1) * bw..(b + 2) * bw], bw, &mut sums);
            let near = &self.near.row(b)[1..];
            for (k, (&mean, _)) in sums.iter().zip(near).enumerate().filter(|(_, (_, &n))| n) {
                f(u0 + 1 + k, v, mean);
            }
        }
    }
}

/// The 3×3 means of the middle row of `rows` (three rows of `width`), away from its ends:
/// each sum taken row by row, left to right (the same bits whatever the vector width).
fn box_means(rows: &[f32], width: usize, out: &mut [f32]) {
    let n = out.len();
    let (top, rest) = rows.split_at(width);
    let (middle, bottom) = rest.split_at(width);
    fn three(r: &[f32], n: usize) -> (&[f32], &[f32], &[f32]) {
        (&r[..n], &r[1..n + 1], &r[2..n + 2])
    }
    let ((a0, a1, a2), (b0, b1, b2), (c0, c1, c2)) = (three(top, n), three(middle, n), three(bottom, n));
    for k in 0..n {
        let mut sum = 0.0;
        sum += a0[k] + a1[k] + a2[k];
        sum += b0[k] + b1[k] + b2[k];
        sum += c0[k] + c1[k] + c2[k];
        out[k] = sum / 9.0;
    }
}

/// The motions one frame of growth compares: the object's estimate, the background's, and
/// where the support was (its centre and transport at the previous frame).
pub(super) struct GrowthMotion<'a, B: Fn(f64, f64) -> (f64, f64)> {
    /// The object's estimated motion from the previous frame to this one.
    pub model: &'a MotionModel,
    /// The background's displacement at a pixel.
    pub background: &'a B,
    /// The integrated centre at the previous frame (pixels).
    pub previous_centre: PixelPoint,
    /// The model transport at the previous frame.
    pub previous_transport: [f64; 6],
}

/// The box `[u0, v0, u1, v1]` of the first frame in which one frame of growth works: the
/// first frame's support box, grown by twice the margin and clipped to the image.
#[derive(Clone, Copy)]
struct GrowthWindow {
    u0: usize,
    v0: usize,
    u1: usize,
    v1: usize,
}

impl GrowthWindow {
    fn width(&self) -> usize {
        self.u1 - self.u0 + 1
    }

    fn height(&self) -> usize {
        self.v1 - self.v0 + 1
    }

    /// The window's index of pixel `(qu, qv)` of the first frame, if inside.
    fn index(&self, (qu, qv): (usize, usize)) -> Option<usize> {
        ((self.u0..=self.u1).contains(&qu) && (self.v0..=self.v1).contains(&qv))
            .then(|| (qv - self.v0) * self.width() + (qu - self.u0))
    }
}

/// One frame of support growth (see [`SupportGrowth`]): the frame's evidence gathered, the
/// object's pixels taken from it, the runs its motion cannot reveal filled, the largest region
/// kept as the first frame's support.
pub(super) fn grow_support<B: Fn(f64, f64) -> (f64, f64)>(
    track: &mut Track,
    previous: &GrayImage,
    image: &GrayImage,
    motion: &GrowthMotion<'_, B>,
    growth: &SupportGrowth,
    transport: SupportTransport,
    centre: PixelPoint,
) {
    let (w, h) = image.dimensions();
    // The evidence of this frame lies near the first frame's support: everything is done in
    // that box of the first frame, `window`, so the cost follows the object's size.
    let Some([a0, b0, a1, b1]) = track.initial_bbox else { return };
    let reach = 2 * (growth.margin + 2);
    let window = GrowthWindow {
        u0: a0.saturating_sub(reach),
        v0: b0.saturating_sub(reach),
        u1: (a1 + reach).min(w - 1),
        v1: (b1 + reach).min(h - 1),
    };
    gather_evidence(track, previous, image, motion, growth, transport, centre, window);
    let mut first = object_pixels(track, growth, window);
    let (du, dv) = motion.model.displacement(motion.previous_centre.u, motion.previous_centre.v);
    if du.hypot(dv) > 0.2 {
        fill_along_motion(&mut first, &track.evidence, growth, window, w, du.abs() >= dv.abs());
    }
    crate::detection::keep_largest_region(&mut first);
    let Some([c0, d0, c1, d1]) = mask_bounding_box(&first) else { return };
    // The window holds the old support's box: writing it back replaces the support.
    let (u0, v0, ww) = (window.u0, window.v0, window.width());
    let support = track.initial_support.as_mut_slice();
    for b in 0..window.height() {
        support[(v0 + b) * w + u0..(v0 + b) * w + u0 + ww].copy_from_slice(first.row(b));
    }
    track.initial_bbox = Some([u0 + c0, v0 + d0, u0 + c1, v0 + d1]);
}

/// Adds this frame's evidence to each pixel of the first frame near the support, and moves
/// the support to `centre`. Each direction alone is fooled by one strip along the object's
/// edge: comparing the current frame with the previous one, the strip the object uncovered
/// looks like the object (the background behind it, displaced, looks like itself); comparing
/// the previous frame with the current one, the strip it is about to cover does. The two
/// strips fall on opposite sides of the object, so a pixel of the first frame takes the
/// smaller of its two evidences.
#[allow(clippy::too_many_arguments)]
fn gather_evidence<B: Fn(f64, f64) -> (f64, f64)>(
    track: &mut Track,
    previous: &GrayImage,
    image: &GrayImage,
    motion: &GrowthMotion<'_, B>,
    growth: &SupportGrowth,
    transport: SupportTransport,
    centre: PixelPoint,
    window: GrowthWindow,
) {
    let w = image.width();
    let mut backward_evidence = vec![f32::NAN; window.width() * window.height()];
    // The support of the previous frame is the one the estimate used.
    if let Some(field) = EvidenceField::new(
        &track.support,
        track.support_bbox,
        growth.margin,
        previous,
        image,
        motion.model,
        motion.background,
        false,
    ) {
        let to_first = first_frame_map(track, transport, motion.previous_centre, &motion.previous_transport);
        field.for_each(|u, v, e| {
            if let Some(i) = to_first(u as f64, v as f64).and_then(|q| window.index(q)) {
                backward_evidence[i] = e;
            }
        });
    }
    move_support(track, transport, centre);
    if let Some(field) = EvidenceField::new(
        &track.support,
        track.support_bbox,
        growth.margin,
        image,
        previous,
        motion.model,
        motion.background,
        true,
    ) {
        let to_first = first_frame_map(track, transport, centre, &track.transport);
        let evidence = &mut track.evidence;
        field.for_each(|u, v, forward| {
            if let Some((qu, qv)) = to_first(u as f64, v as f64) {
                let Some(i) = window.index((qu, qv)) else { return };
                let backward = backward_evidence[i];
                if !backward.is_nan() {
                    let e = &mut evidence[qv * w + qu];
                    *e = growth.decay * *e + forward.min(backward).clamp(-growth.limit, growth.limit);
                }
            }
        });
    }
}

/// The window's pixels of the object: a pixel joins on evidence of the object's motion and
/// leaves only on evidence of the background's, so noise on a texture-less pixel moves it
/// neither way.
fn object_pixels(track: &Track, growth: &SupportGrowth, window: GrowthWindow) -> SupportMask {
    let w = track.initial_support.width();
    let evidence = &track.evidence;
    Image::from_fn(window.width(), window.height(), |a, b| {
        let i = (window.v0 + b) * w + window.u0 + a;
        let e = evidence[i];
        e > growth.threshold || (track.initial_support.as_slice()[i] && e >= -growth.threshold)
    })
}

/// Motion reveals only the edges across it: a pixel with no evidence either way, between two
/// object pixels along the motion (`along_rows`: mostly horizontal), lies on a run of the
/// object's surface that does not change along the motion (an edge with the background there
/// would have shown); it joins the object.
fn fill_along_motion(
    first: &mut SupportMask,
    evidence: &[f32],
    growth: &SupportGrowth,
    window: GrowthWindow,
    w: usize,
    along_rows: bool,
) {
    let (ww, wh) = (window.width(), window.height());
    let unknown =
        |a: usize, b: usize| evidence[(window.v0 + b) * w + window.u0 + a].abs() <= growth.threshold;
    let mask = first.as_mut_slice();
    let (lines, length) = if along_rows { (0..wh, ww) } else { (0..ww, wh) };
    for line in lines {
        // (window column, window row) of the k-th pixel of the line.
        let at = |k: usize| if along_rows { (k, line) } else { (line, k) };
        let index = |k: usize| {
            let (a, b) = at(k);
            b * ww + a
        };
        let mut last_object: Option<usize> = None;
        for k in 0..length {
            let i = index(k);
            if mask[i] {
                if let Some(j) = last_object {
                    if j + 1 < k && (j + 1..k).all(|m| unknown(at(m).0, at(m).1)) {
                        (j + 1..k).for_each(|m| mask[index(m)] = true);
                    }
                }
                last_object = Some(k);
            } else if !unknown(at(k).0, at(k).1) {
                last_object = None;
            }
        }
    }
}

/// The pixel of the first frame (nearest) that pixel `(u, v)` of the current frame shows.
pub(super) fn first_frame_map(
    track: &Track,
    transport: SupportTransport,
    centre: PixelPoint,
    model_transport: &[f64; 6],
) -> impl Fn(f64, f64) -> Option<(usize, usize)> {
    let (w, h) = track.initial_support.dimensions();
    let inverse = match transport {
        SupportTransport::Translation => {
            let (du, dv) = ((centre.u - track.s0_px.u).round(), (centre.v - track.s0_px.v).round());
            Some([1.0, 0.0, -du, 0.0, 1.0, -dv])
        }
        SupportTransport::Model => invert_affine(model_transport),
    };
    // A translation by whole pixels maps without rounding.
    let shift = match (transport, inverse) {
        (SupportTransport::Translation, Some(m)) => Some((m[2] as i64, m[5] as i64)),
        _ => None,
    };
    move |u, v| {
        let (x, y) = match shift {
            Some((du, dv)) => ((u as i64 + du) as f64, (v as i64 + dv) as f64),
            None => {
                let m = inverse?;
                ((m[0] * u + m[1] * v + m[2]).round(), (m[3] * u + m[4] * v + m[5]).round())
            }
        };
        (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h).then_some((x as usize, y as usize))
    }
}

/// The pixel of the first frame (nearest) that pixel `(u, v)` of the current frame shows, for
/// the appearance template: about the integrated centre `centre`, by the linear part `L` of
/// the composed models (the object's turn and change of size),
///
/// ```text
/// q = s0 + L⁻¹ (p - s)
/// ```
///
/// The translation is the integrated centre's, as for [`SupportTransport::Translation`]:
/// the composed models' own translation drifts from it while the support is partly occluded,
/// and a template read off the object then scores a still occluder as the object (the `post`
/// preset: 99 frames on the post). A singular `L` maps by the translation alone.
pub(super) fn template_map(track: &Track, centre: PixelPoint) -> impl Fn(f64, f64) -> Option<(usize, usize)> {
    let (w, h) = track.initial_support.dimensions();
    let [a, b, _, d, e, _] = track.transport;
    let det = a * e - b * d;
    let inverse = if det.is_finite() && det.abs() > 1e-6 {
        [e / det, -b / det, -d / det, a / det]
    } else {
        [1.0, 0.0, 0.0, 1.0]
    };
    let (s0, s) = (track.s0_px, centre);
    move |u, v| {
        let (du, dv) = (u - s.u, v - s.v);
        let x = (s0.u + inverse[0] * du + inverse[1] * dv).round();
        let y = (s0.v + inverse[2] * du + inverse[3] * dv).round();
        (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h).then_some((x as usize, y as usize))
    }
}

/// The support of the current frame from the first one.
pub(super) fn move_support(track: &mut Track, transport: SupportTransport, centre: PixelPoint) {
    let mask = &track.initial_support;
    let (w, h) = mask.dimensions();
    // Only the box the support leaves and the box it comes to are written: the cost follows
    // the object's size, not the image's.
    let old = track.support_bbox.take();
    let Some([a0, b0, a1, b1]) = track.initial_bbox else {
        clear_box(track, old);
        return;
    };
    let corners =
        [(a0 as f64, b0 as f64), (a1 as f64, b0 as f64), (a0 as f64, b1 as f64), (a1 as f64, b1 as f64)];
    let (forward, inverse): ([f64; 6], [f64; 6]) = match transport {
        SupportTransport::Translation => {
            // The mask moves with the integrated motion of the object (its shift from s0).
            let (du, dv) = ((centre.u - track.s0_px.u).round(), (centre.v - track.s0_px.v).round());
            ([1.0, 0.0, du, 0.0, 1.0, dv], [1.0, 0.0, -du, 0.0, 1.0, -dv])
        }
        SupportTransport::Model => match invert_affine(&track.transport) {
            Some(inv) => (track.transport, inv),
            None => {
                clear_box(track, old);
                return;
            }
        },
    };
    let mapped = corners.map(|(x, y)| {
        (forward[0] * x + forward[1] * y + forward[2], forward[3] * x + forward[4] * y + forward[5])
    });
    let lo = |f: fn(&(f64, f64)) -> f64| mapped.iter().map(f).fold(f64::INFINITY, f64::min).floor() - 1.0;
    let hi = |f: fn(&(f64, f64)) -> f64| mapped.iter().map(f).fold(f64::NEG_INFINITY, f64::max).ceil() + 1.0;
    let clip = |x: f64, n: usize| x.clamp(0.0, (n - 1) as f64) as usize;
    let (u0, v0, u1, v1) =
        (clip(lo(|p| p.0), w), clip(lo(|p| p.1), h), clip(hi(|p| p.0), w), clip(hi(|p| p.1), h));
    clear_box(track, old);
    let mask = &track.initial_support;
    let support = track.support.as_mut_slice();
    let gray = track.support_gray.as_mut_slice();
    let mut found = false;
    if transport == SupportTransport::Translation && inverse[2].is_finite() && inverse[5].is_finite() {
        // A shift by whole pixels (`inverse` is `[1 0 -du; 0 1 -dv]`): the same pixels as the
        // general map below, in integers, without rounding.
        let (du, dv) = (-inverse[2] as i64, -inverse[5] as i64);
        for v in v0..=v1 {
            let sv = v as i64 - dv;
            for u in u0..=u1 {
                let su = u as i64 - du;
                let inside = su >= 0 && sv >= 0 && mask.get(su as usize, sv as usize).unwrap_or(false);
                support[v * w + u] = inside;
                gray[v * w + u] = if inside { 255 } else { 0 };
                found |= inside;
            }
        }
        if found {
            track.support_bbox = Some([u0, v0, u1, v1]);
        }
        return;
    }
    for v in v0..=v1 {
        for u in u0..=u1 {
            let (x, y) = (u as f64, v as f64);
            let su = (inverse[0] * x + inverse[1] * y + inverse[2]).round();
            let sv = (inverse[3] * x + inverse[4] * y + inverse[5]).round();
            let inside = su >= 0.0 && sv >= 0.0 && mask.get(su as usize, sv as usize).unwrap_or(false);
            support[v * w + u] = inside;
            gray[v * w + u] = if inside { 255 } else { 0 };
            found |= inside;
        }
    }
    if found {
        track.support_bbox = Some([u0, v0, u1, v1]);
    }
}

/// Clears the support (and its gray image) in `bbox`.
pub(super) fn clear_box(track: &mut Track, bbox: Option<[usize; 4]>) {
    let Some([u0, v0, u1, v1]) = bbox else { return };
    let w = track.support.width();
    for v in v0..=v1 {
        track.support.as_mut_slice()[v * w + u0..=v * w + u1].fill(false);
        track.support_gray.as_mut_slice()[v * w + u0..=v * w + u1].fill(0);
    }
}

/// The affine map `p ↦ p + d(p)` of `model`, exact for the constant and affine models and
/// its tangent at `(u, v)` for the quadratic one: `[a b c; d e f]`.
pub(super) fn affine_at(model: &MotionModel, u: f64, v: f64) -> [f64; 6] {
    let (d0u, d0v) = model.displacement(u, v);
    let (dxu, dxv) = model.displacement(u + 1.0, v);
    let (dyu, dyv) = model.displacement(u, v + 1.0);
    let j = Matrix2::new(1.0 + dxu - d0u, dyu - d0u, dxv - d0v, 1.0 + dyv - d0v);
    // p' = (u, v) + d0 + J (p - (u, v))
    let c = u + d0u - j[(0, 0)] * u - j[(0, 1)] * v;
    let f = v + d0v - j[(1, 0)] * u - j[(1, 1)] * v;
    [j[(0, 0)], j[(0, 1)], c, j[(1, 0)], j[(1, 1)], f]
}

/// `a ∘ b` for affine maps `[a b c; d e f]`.
pub(super) fn compose(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    [
        a[0] * b[0] + a[1] * b[3],
        a[0] * b[1] + a[1] * b[4],
        a[0] * b[2] + a[1] * b[5] + a[2],
        a[3] * b[0] + a[4] * b[3],
        a[3] * b[1] + a[4] * b[4],
        a[3] * b[2] + a[4] * b[5] + a[5],
    ]
}

pub(super) fn invert_affine(a: &[f64; 6]) -> Option<[f64; 6]> {
    let det = a[0] * a[4] - a[1] * a[3];
    if !det.is_finite() || det.abs() < 1e-9 {
        return None;
    }
    let (i0, i1, i3, i4) = (a[4] / det, -a[1] / det, -a[3] / det, a[0] / det);
    Some([i0, i1, -(i0 * a[2] + i1 * a[5]), i3, i4, -(i3 * a[2] + i4 * a[5])])
}

/// Set pixels of `mask` in `bbox` (which holds all of them).
pub(super) fn count_in(mask: &SupportMask, bbox: Option<[usize; 4]>) -> usize {
    let Some([u0, v0, u1, v1]) = bbox else { return 0 };
    (v0..=v1).map(|v| mask.row(v)[u0..=u1].iter().filter(|&&b| b).count()).sum()
}

pub(super) fn centre_of_gravity(mask: &SupportMask) -> Option<PixelPoint> {
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0usize);
    for_each_set_pixel(mask, |u, v| {
        su += u as f64;
        sv += v as f64;
        n += 1;
    });
    (n > 0).then(|| PixelPoint::new(su / n as f64, sv / n as f64))
}

/// Calls `f(u, v)` for every set pixel of `mask`, in row-major order. A support covers a
/// small part of the image: a row without one is passed over in one vectorised pass.
pub(super) fn for_each_set_pixel(mask: &SupportMask, mut f: impl FnMut(usize, usize)) {
    let w = mask.width();
    for (v, row) in mask.as_slice().chunks_exact(w.max(1)).enumerate() {
        if !row.iter().fold(false, |a, &b| a | b) {
            continue;
        }
        for (u, _) in row.iter().enumerate().filter(|(_, &b)| b) {
            f(u, v);
        }
    }
}

/// The window `(u, v, width, height)` of `image`, refused if it does not fit.
pub(super) fn crop_image(
    image: &GrayImage,
    (u0, v0, w, h): (usize, usize, usize, usize),
) -> Result<GrayImage> {
    let (iw, ih) = image.dimensions();
    if w < 3 || h < 3 || u0 + w > iw || v0 + h > ih {
        return Err(Error::SizeMismatch {
            what: "detection window (at least 3x3, inside the image)",
            expected: format!("inside {iw}x{ih}"),
            got: format!("{w}x{h} at ({u0}, {v0})"),
        });
    }
    Ok(Image::from_fn(w, h, |u, v| image.at(u0 + u, v0 + v)))
}

/// The mask of a caller's region, checked against the image size.
pub(super) fn region_mask(region: &InitialRegion, w: usize, h: usize) -> Result<SupportMask> {
    match region {
        InitialRegion::Rectangle { u, v, width, height } => {
            if *width == 0 || *height == 0 || u + width > w || v + height > h {
                return Err(Error::SizeMismatch {
                    what: "initial region (a rectangle inside the image)",
                    expected: format!("inside {w}x{h}"),
                    got: format!("{width}x{height} at ({u}, {v})"),
                });
            }
            Ok(Image::from_fn(w, h, |a, b| (*u..u + width).contains(&a) && (*v..v + height).contains(&b)))
        }
        InitialRegion::Mask(mask) => {
            if mask.dimensions() != (w, h) {
                return Err(Error::SizeMismatch {
                    what: "initial region mask",
                    expected: format!("{w}x{h}"),
                    got: format!("{}x{}", mask.width(), mask.height()),
                });
            }
            Ok(mask.clone())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_maps_compose_and_invert() {
        let a = [1.1, 0.1, 3.0, -0.05, 0.95, -2.0];
        let b = [0.9, -0.2, 1.0, 0.3, 1.2, 4.0];
        let ab = compose(&a, &b);
        let (x, y) = (7.0, -3.0);
        let apply = |m: &[f64; 6], x: f64, y: f64| (m[0] * x + m[1] * y + m[2], m[3] * x + m[4] * y + m[5]);
        let (bx, by) = apply(&b, x, y);
        let direct = apply(&a, bx, by);
        let composed = apply(&ab, x, y);
        assert!((direct.0 - composed.0).abs() < 1e-12 && (direct.1 - composed.1).abs() < 1e-12);
        let inv = invert_affine(&ab).unwrap();
        let back = apply(&inv, composed.0, composed.1);
        assert!((back.0 - x).abs() < 1e-12 && (back.1 - y).abs() < 1e-12);
    }

    #[test]
    fn the_affine_map_of_an_affine_model_is_exact() {
        use crate::motion::MotionModelKind;
        // Affine parameters about an origin: d = (c1 + a1 x + a2 y, c2 + a3 x + a4 y).
        let model = MotionModel::new(
            MotionModelKind::Affine,
            [40.0, 30.0],
            [1.5, -0.5, 0.02, -0.01, 0.015, 0.03, 0.0, 0.0],
        );
        let m = affine_at(&model, 12.0, 50.0);
        for (u, v) in [(0.0, 0.0), (100.0, 3.0), (-20.0, 70.0)] {
            let (du, dv) = model.displacement(u, v);
            let (mu, mv) = (m[0] * u + m[1] * v + m[2], m[3] * u + m[4] * v + m[5]);
            assert!((mu - (u + du)).abs() < 1e-9 && (mv - (v + dv)).abs() < 1e-9);
        }
    }
}
