//! Moving-object detection by image differencing (Crétual & Chaumette 1998 Sec. 3.1, SPEC section 5
//! "Detection").
//!
//! With the camera still, each of two successive images is averaged over 3×3 pixels (against
//! sensor noise), the absolute difference of the averaged images is thresholded, and the moving
//! region is kept under the single-moving-object assumption: the largest connected component of
//! the changed pixels, optionally closed and hole-filled. Its support mask starts the motion
//! estimation, and its centre of gravity is the initial position `s_0` of the tracking task.
//!
//! The changed region is the union of the object's old and new footprints, so its centre of
//! gravity lies about half the inter-image displacement behind the object's current centre
//! (under a pixel at the speeds the detection is meant for).

use crate::camera::PixelPoint;
use crate::error::{Error, Result};
use crate::image::{GrayImage, Image};

/// A binary support mask: `true` where the pixel belongs to the region.
pub type SupportMask = Image<bool>;

/// Settings of [`detect_moving_object`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectionParameters {
    /// Threshold on `|mean3x3(I2) - mean3x3(I1)|`, in gray levels; a pixel whose averaged
    /// difference is strictly above it has changed.
    pub threshold: f32,
    /// Radius (pixels) of the square structuring element of the morphological closing that
    /// joins fragments of the moving region before the largest component is kept; 0 for none.
    pub closing_radius: usize,
    /// Whether holes inside the kept region (parts of the object whose texture barely changed)
    /// are filled.
    pub fill_holes: bool,
    /// Smallest area (pixels) of the kept region for it to count as a moving object.
    pub min_area: usize,
}

impl Default for DetectionParameters {
    /// Threshold 10 gray levels, closing radius 2 px, holes filled, at least 20 pixels.
    fn default() -> Self {
        Self { threshold: 10.0, closing_radius: 2, fill_holes: true, min_area: 20 }
    }
}

impl DetectionParameters {
    fn validate(&self) -> Result<()> {
        let t = self.threshold;
        if !(t.is_finite() && t >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "threshold",
                value: f64::from(t),
                allowed: "a finite number of gray levels >= 0",
            });
        }
        Ok(())
    }
}

/// The moving region found by [`detect_moving_object`].
#[derive(Debug, Clone, PartialEq)]
pub struct MovingObject {
    mask: SupportMask,
    area: usize,
    centre_of_gravity: PixelPoint,
    bounding_box: [usize; 4],
    changed_pixels: usize,
}

impl MovingObject {
    /// The region of `mask` (its area, centre of gravity and bounding box), with
    /// `changed_pixels` changed pixels in the whole image; `None` for an empty mask.
    pub fn from_mask(mask: SupportMask, changed_pixels: usize) -> Result<Option<Self>> {
        let (w, h) = mask.dimensions();
        let Some(bounding_box) = bounding_box(mask.as_slice(), w, h) else { return Ok(None) };
        let (mut su, mut sv, mut area) = (0u64, 0u64, 0usize);
        for (i, _) in mask.as_slice().iter().enumerate().filter(|(_, &b)| b) {
            su += (i % w) as u64;
            sv += (i / w) as u64;
            area += 1;
        }
        let centre_of_gravity = PixelPoint::new(su as f64 / area as f64, sv as f64 / area as f64);
        Ok(Some(Self { mask, area, centre_of_gravity, bounding_box, changed_pixels }))
    }

    /// The support mask of the moving region (image-sized).
    pub fn mask(&self) -> &SupportMask {
        &self.mask
    }
    /// The mask, by value.
    pub fn into_mask(self) -> SupportMask {
        self.mask
    }
    /// Number of pixels of the mask.
    pub fn area(&self) -> usize {
        self.area
    }
    /// Centre of gravity of the mask, in pixels: the initial position `s_0`.
    pub fn centre_of_gravity(&self) -> PixelPoint {
        self.centre_of_gravity
    }
    /// `[u_min, v_min, u_max, v_max]` of the mask (inclusive).
    pub fn bounding_box(&self) -> [usize; 4] {
        self.bounding_box
    }
    /// Number of pixels above the threshold in the whole image, before the region was
    /// selected (a large excess over [`area`](Self::area) means other things moved too).
    pub fn changed_pixels(&self) -> usize {
        self.changed_pixels
    }
}

/// Detects the moving object between two successive images taken by a still camera.
///
/// The changed pixels are those where `|mean3x3(current) - mean3x3(previous)| > threshold`
/// (borders replicated). Since averaging is linear this is the 3×3 mean of the difference,
/// computed in one pass in integers. The changed pixels are closed (dilation then erosion by a
/// `(2r+1)²` square), the largest 8-connected component is kept, and its holes are filled.
///
/// Returns `Ok(None)` when nothing moved: no pixel above the threshold, or a largest region
/// smaller than `min_area`. Errors: images of different sizes or smaller than 3×3
/// ([`Error::SizeMismatch`]), a NaN or negative threshold ([`Error::InvalidParameter`]).
///
/// ```
/// use vservo::detection::{detect_moving_object, DetectionParameters};
/// use vservo::image::GrayImage;
/// // A textured 10×10 block moves 2 px right over a uniform background: the changed region
/// // is the union of both footprints, u in 20..32, v in 20..30.
/// let frame = |x0: usize| GrayImage::from_fn(64, 64, |u, v| {
///     let inside = (x0..x0 + 10).contains(&u) && (20..30).contains(&v);
///     if inside { (40 + 40 * ((7 * (u - x0) + 13 * v) % 5)) as u8 } else { 20 }
/// });
/// let found = detect_moving_object(&frame(20), &frame(22), &DetectionParameters::default())
///     .unwrap()
///     .expect("something moved");
/// let g = found.centre_of_gravity();
/// assert!((g.u - 25.5).abs() < 1.0 && (g.v - 24.5).abs() < 1.0);
/// ```
pub fn detect_moving_object(
    previous: &GrayImage,
    current: &GrayImage,
    params: &DetectionParameters,
) -> Result<Option<MovingObject>> {
    params.validate()?;
    let (w, h) = previous.dimensions();
    current.check_size("current image (detection)", w, h)?;
    if w < 3 || h < 3 {
        return Err(Error::SizeMismatch {
            what: "images (detection)",
            expected: "at least 3x3".to_string(),
            got: format!("{w}x{h}"),
        });
    }
    let mut changed = changed_pixels(previous.as_slice(), current.as_slice(), w, h, params.threshold);
    let changed_count = changed.iter().filter(|&&c| c).count();
    if changed_count == 0 {
        return Ok(None);
    }
    if params.closing_radius > 0 {
        changed = close(&changed, w, h, params.closing_radius);
    }
    let mut region = largest_component(&changed, w, h);
    if params.fill_holes {
        fill_holes(&mut region, w, h);
    }
    let mut area = 0usize;
    let (mut su, mut sv) = (0u64, 0u64);
    let mut bb = [usize::MAX, usize::MAX, 0, 0];
    for v in 0..h {
        for (u, &inside) in region[v * w..(v + 1) * w].iter().enumerate() {
            if inside {
                area += 1;
                su += u as u64;
                sv += v as u64;
                bb = [bb[0].min(u), bb[1].min(v), bb[2].max(u), bb[3].max(v)];
            }
        }
    }
    if area == 0 || area < params.min_area {
        return Ok(None);
    }
    let centre_of_gravity = PixelPoint::new(su as f64 / area as f64, sv as f64 / area as f64);
    let mask = Image::from_vec(w, h, region)?;
    Ok(Some(MovingObject { mask, area, centre_of_gravity, bounding_box: bb, changed_pixels: changed_count }))
}

/// `|Σ3x3 (current - previous)| > 9 threshold`, borders replicated.
fn changed_pixels(prev: &[u8], cur: &[u8], w: usize, h: usize, threshold: f32) -> Vec<bool> {
    // |s| > 9t  <=>  |s| > floor(9t) for an integer s.
    let limit = (9.0 * f64::from(threshold)).floor().min(f64::from(i32::MAX)) as i32;
    // Horizontal 3-sums of the difference (3 × 255 fits an i16).
    let mut hsum = vec![0i16; w * h];
    let mut d = vec![0i16; w];
    for v in 0..h {
        let p = &prev[v * w..(v + 1) * w];
        let c = &cur[v * w..(v + 1) * w];
        for ((d, &c), &p) in d.iter_mut().zip(c).zip(p) {
            *d = i16::from(c) - i16::from(p);
        }
        let o = &mut hsum[v * w..(v + 1) * w];
        o[0] = 2 * d[0] + d[1];
        for (o, t) in o[1..w - 1].iter_mut().zip(d.windows(3)) {
            *o = t[0] + t[1] + t[2];
        }
        o[w - 1] = d[w - 2] + 2 * d[w - 1];
    }
    let mut out = vec![false; w * h];
    for v in 0..h {
        let a = &hsum[v.saturating_sub(1) * w..][..w];
        let m = &hsum[v * w..][..w];
        let b = &hsum[(v + 1).min(h - 1) * w..][..w];
        for (((o, &a), &m), &b) in out[v * w..(v + 1) * w].iter_mut().zip(a).zip(m).zip(b) {
            let s = i32::from(a) + i32::from(m) + i32::from(b);
            *o = s.abs() > limit;
        }
    }
    out
}

/// Rows of a binary image packed 64 pixels a word (bit `u % 64` of word `u / 64`).
struct PackedRows {
    words: usize,
    bits: Vec<u64>,
}

impl PackedRows {
    fn pack(mask: &[bool], w: usize, h: usize) -> Self {
        let words = w.div_ceil(64);
        let mut bits = vec![0u64; words * h];
        for v in 0..h {
            for (i, chunk) in mask[v * w..(v + 1) * w].chunks(64).enumerate() {
                bits[v * words + i] = chunk.iter().rev().fold(0u64, |acc, &m| (acc << 1) | u64::from(m));
            }
        }
        Self { words, bits }
    }

    fn unpack(&self, w: usize, h: usize) -> Vec<bool> {
        let mut out = vec![false; w * h];
        for v in 0..h {
            for (i, chunk) in out[v * w..(v + 1) * w].chunks_mut(64).enumerate() {
                let word = self.bits[v * self.words + i];
                for (b, o) in chunk.iter_mut().enumerate() {
                    *o = (word >> b) & 1 == 1;
                }
            }
        }
        out
    }
}

/// `y[u] = x[u - k]` for a signed `k`, bits shifted in from outside the row set to `fill`.
fn shift_row(x: &[u64], k: i64, fill: bool, out: &mut [u64]) {
    let n = x.len() as i64;
    let word = |i: i64| {
        if (0..n).contains(&i) {
            x[i as usize]
        } else if fill {
            u64::MAX
        } else {
            0
        }
    };
    let (q, b) = (k.div_euclid(64), k.rem_euclid(64) as u32);
    for (i, o) in out.iter_mut().enumerate() {
        let src = i as i64 - q;
        *o = if b == 0 { word(src) } else { (word(src) << b) | (word(src - 1) >> (64 - b)) };
    }
}

/// Binary dilation (`grow = true`) or erosion by a `(2r+1)`-wide square, separable, window
/// clipped to the image (outside pixels do not count), so closing does not eat the border.
/// Works on rows packed in 64-bit words: a pass is a few shifts and ORs (ANDs) a word.
fn morph(packed: &PackedRows, w: usize, h: usize, r: usize, grow: bool) -> PackedRows {
    let words = packed.words;
    // Outside pixels are "set" for an erosion and "unset" for a dilation: either way they do
    // not change the result, which is the clipped window.
    let pad = if grow || w.is_multiple_of(64) { 0 } else { u64::MAX << (w % 64) };
    let mut horizontal = vec![0u64; words * h];
    let mut row = vec![0u64; words];
    let mut shifted = vec![0u64; words];
    for v in 0..h {
        row.copy_from_slice(&packed.bits[v * words..(v + 1) * words]);
        row[words - 1] |= pad;
        let acc = &mut horizontal[v * words..(v + 1) * words];
        acc.copy_from_slice(&row);
        for k in 1..=r as i64 {
            for s in [k, -k] {
                shift_row(&row, s, !grow, &mut shifted);
                for (a, &b) in acc.iter_mut().zip(&shifted) {
                    *a = if grow { *a | b } else { *a & b };
                }
            }
        }
    }
    let mut out = PackedRows { words, bits: vec![0u64; words * h] };
    for v in 0..h {
        let acc = &mut out.bits[v * words..(v + 1) * words];
        acc.copy_from_slice(&horizontal[v * words..(v + 1) * words]);
        for n in v.saturating_sub(r)..=(v + r).min(h - 1) {
            for (a, &b) in acc.iter_mut().zip(&horizontal[n * words..(n + 1) * words]) {
                *a = if grow { *a | b } else { *a & b };
            }
        }
    }
    out
}

fn close(mask: &[bool], w: usize, h: usize, r: usize) -> Vec<bool> {
    let packed = PackedRows::pack(mask, w, h);
    let dilated = morph(&packed, w, h, r, true);
    morph(&dilated, w, h, r, false).unpack(w, h)
}

/// The largest 8-connected component of `mask` (ties: the first found in raster order).
fn largest_component(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
    // Pixels not yet visited; a component's pixels `(u, v)` are listed in the order they were
    // reached (kept as coordinates: no division per pixel).
    let mut remaining = mask.to_vec();
    let mut component: Vec<(usize, usize)> = Vec::new();
    let mut best: Vec<(usize, usize)> = Vec::new();
    for start in 0..w * h {
        if !remaining[start] {
            continue;
        }
        remaining[start] = false;
        component.clear();
        component.push((start % w, start / w));
        let mut next = 0;
        while next < component.len() {
            let (u, v) = component[next];
            next += 1;
            if u > 0 && v > 0 && u + 1 < w && v + 1 < h {
                // Inside the border: the 8 neighbours without clipping.
                for (nu, nv) in [
                    (u - 1, v - 1),
                    (u, v - 1),
                    (u + 1, v - 1),
                    (u - 1, v),
                    (u + 1, v),
                    (u - 1, v + 1),
                    (u, v + 1),
                    (u + 1, v + 1),
                ] {
                    let j = nv * w + nu;
                    if remaining[j] {
                        remaining[j] = false;
                        component.push((nu, nv));
                    }
                }
                continue;
            }
            for nv in v.saturating_sub(1)..=(v + 1).min(h - 1) {
                for nu in u.saturating_sub(1)..=(u + 1).min(w - 1) {
                    let j = nv * w + nu;
                    if remaining[j] {
                        remaining[j] = false;
                        component.push((nu, nv));
                    }
                }
            }
        }
        if component.len() > best.len() {
            std::mem::swap(&mut best, &mut component);
        }
    }
    let mut out = vec![false; w * h];
    for (u, v) in best {
        out[v * w + u] = true;
    }
    out
}

/// Sets the background pixels not 4-connected to the image border (the holes).
///
/// Background outside the region's bounding box is connected to the border through the
/// outside of the box, so the flood runs only in the box grown by one pixel (clipped).
fn fill_holes(mask: &mut [bool], w: usize, h: usize) {
    let Some(bb) = bounding_box(mask, w, h) else { return };
    let (u0, v0) = (bb[0].saturating_sub(1), bb[1].saturating_sub(1));
    let (u1, v1) = ((bb[2] + 1).min(w - 1), (bb[3] + 1).min(h - 1));
    let (bw, bh) = (u1 - u0 + 1, v1 - v0 + 1);
    let idx = |u: usize, v: usize| (v0 + v) * w + u0 + u;
    let mut outside = vec![false; bw * bh];
    let mut stack = Vec::new();
    let seed = |u: usize, v: usize, outside: &mut [bool], stack: &mut Vec<usize>| {
        let i = v * bw + u;
        if !mask[idx(u, v)] && !outside[i] {
            outside[i] = true;
            stack.push(i);
        }
    };
    for u in 0..bw {
        seed(u, 0, &mut outside, &mut stack);
        seed(u, bh - 1, &mut outside, &mut stack);
    }
    for v in 0..bh {
        seed(0, v, &mut outside, &mut stack);
        seed(bw - 1, v, &mut outside, &mut stack);
    }
    while let Some(i) = stack.pop() {
        let (u, v) = (i % bw, i / bw);
        let mut visit = |u: usize, v: usize| {
            let j = v * bw + u;
            if !mask[idx(u, v)] && !outside[j] {
                outside[j] = true;
                stack.push(j);
            }
        };
        if u > 0 {
            visit(u - 1, v);
        }
        if u + 1 < bw {
            visit(u + 1, v);
        }
        if v > 0 {
            visit(u, v - 1);
        }
        if v + 1 < bh {
            visit(u, v + 1);
        }
    }
    for v in 0..bh {
        for u in 0..bw {
            if !outside[v * bw + u] {
                mask[idx(u, v)] = true;
            }
        }
    }
}

/// `[u_min, v_min, u_max, v_max]` (inclusive) of a mask's set pixels, `None` if there is none.
pub(crate) fn mask_bounding_box(mask: &SupportMask) -> Option<[usize; 4]> {
    let (w, h) = mask.dimensions();
    bounding_box(mask.as_slice(), w, h)
}

fn bounding_box(mask: &[bool], w: usize, h: usize) -> Option<[usize; 4]> {
    let mut bb: Option<[usize; 4]> = None;
    for v in 0..h {
        let row = &mask[v * w..(v + 1) * w];
        let (Some(first), Some(last)) = (row.iter().position(|&m| m), row.iter().rposition(|&m| m)) else {
            continue;
        };
        bb = Some(match bb {
            None => [first, v, last, v],
            Some(b) => [b[0].min(first), b[1], b[2].max(last), v],
        });
    }
    bb
}

/// Erodes a mask by a `(2r+1)`-wide square (window clipped to the image): a support that keeps
/// away from the region's boundary, where the detected union of footprints overlaps the
/// background.
pub fn erode_mask(mask: &SupportMask, radius: usize) -> SupportMask {
    let (w, h) = mask.dimensions();
    if radius == 0 || w == 0 || h == 0 {
        return mask.clone();
    }
    let packed = PackedRows::pack(mask.as_slice(), w, h);
    let eroded = morph(&packed, w, h, radius, false).unpack(w, h);
    Image::from_fn(w, h, |u, v| eroded[v * w + u])
}

/// The object's region from the evidence of its motion: the pixels near `region` (within
/// `margin` px) that the object's motion `displacement` (from `previous` to `current`,
/// pixels) explains better than a still background does, the largest such component with its
/// holes filled.
///
/// ```text
/// e_obj(p) = Σ3x3 |I_k(q) - I_{k-1}(q - d(q))|     e_bg(p) = Σ3x3 |I_k(q) - I_{k-1}(q)|
/// object(p)  ⇔  e_obj(p) + 9 τ < e_bg(p)
/// ```
///
/// with `τ` (gray levels) the margin a pixel's evidence must clear (above the sensor noise).
/// Differencing thresholds the 3×3 mean of the *signed* difference, which cancels inside a
/// shifted texture, so its region misses the parts of the object whose texture runs along the
/// motion; comparing the two motions' absolute residuals finds them. Like the changed
/// region, the result also holds the strip the object uncovered (the background there is
/// explained by both motions): it is the union of both footprints, its centre of gravity
/// midway between the two positions. Returns `None` if nothing is left.
pub fn refine_region(
    previous: &GrayImage,
    current: &GrayImage,
    region: &SupportMask,
    displacement: impl Fn(f64, f64) -> (f64, f64),
    margin: usize,
    tau: f32,
) -> Result<Option<SupportMask>> {
    let (w, h) = previous.dimensions();
    current.check_size("current image (region refinement)", w, h)?;
    region.check_size("region (region refinement)", w, h)?;
    let Some([u0, v0, u1, v1]) = bounding_box(region.as_slice(), w, h) else { return Ok(None) };
    let (u0, v0) = (u0.saturating_sub(margin + 1), v0.saturating_sub(margin + 1));
    let (u1, v1) = ((u1 + margin + 1).min(w - 1), (v1 + margin + 1).min(h - 1));
    let (bw, bh) = (u1 - u0 + 1, v1 - v0 + 1);
    // Per-pixel residual difference e_bg - e_obj over the box (0 where the displaced point
    // leaves the image: no evidence).
    let mut diff = vec![0f32; bw * bh];
    for v in v0..=v1 {
        for u in u0..=u1 {
            let c = f32::from(current.at(u, v));
            let e_bg = (c - f32::from(previous.at(u, v))).abs();
            let (du, dv) = displacement(u as f64, v as f64);
            let Some(sample) = previous.bilinear(u as f64 - du, v as f64 - dv) else { continue };
            diff[(v - v0) * bw + (u - u0)] = e_bg - (c - sample).abs();
        }
    }
    let near = {
        let packed = PackedRows::pack(region.as_slice(), w, h);
        morph(&packed, w, h, margin, true).unpack(w, h)
    };
    let limit = 9.0 * tau;
    let mut object = vec![false; w * h];
    for v in (v0 + 1)..v1 {
        for u in (u0 + 1)..u1 {
            if !near[v * w + u] {
                continue;
            }
            let mut sum = 0.0;
            for b in v - 1..=v + 1 {
                let row = &diff[(b - v0) * bw..][..bw];
                sum += row[u - 1 - u0] + row[u - u0] + row[u + 1 - u0];
            }
            object[v * w + u] = sum > limit;
        }
    }
    let mut kept = largest_component(&object, w, h);
    fill_holes(&mut kept, w, h);
    if !kept.iter().any(|&b| b) {
        return Ok(None);
    }
    Ok(Some(Image::from_vec(w, h, kept)?))
}

/// Keeps the largest 8-connected component of `mask` and fills its holes (in place). Works in
/// the mask's bounding box (plus a one-pixel rim), so its cost follows the region's size, not
/// the image's.
pub fn keep_largest_region(mask: &mut SupportMask) {
    let (w, h) = mask.dimensions();
    let Some([u0, v0, u1, v1]) = bounding_box(mask.as_slice(), w, h) else { return };
    let (u0, v0) = (u0.saturating_sub(1), v0.saturating_sub(1));
    let (u1, v1) = ((u1 + 1).min(w - 1), (v1 + 1).min(h - 1));
    let (bw, bh) = (u1 - u0 + 1, v1 - v0 + 1);
    let mut window = Vec::with_capacity(bw * bh);
    for v in v0..=v1 {
        window.extend_from_slice(&mask.row(v)[u0..=u1]);
    }
    let mut kept = largest_component(&window, bw, bh);
    fill_holes(&mut kept, bw, bh);
    let data = mask.as_mut_slice();
    for (b, v) in (v0..=v1).enumerate() {
        data[v * w + u0..=v * w + u1].copy_from_slice(&kept[b * bw..(b + 1) * bw]);
    }
}

/// Dilates a mask by a `(2r+1)`-wide square (window clipped to the image).
pub fn dilate_mask(mask: &SupportMask, radius: usize) -> SupportMask {
    let (w, h) = mask.dimensions();
    if radius == 0 || w == 0 || h == 0 {
        return mask.clone();
    }
    let packed = PackedRows::pack(mask.as_slice(), w, h);
    let grown = morph(&packed, w, h, radius, true).unpack(w, h);
    Image::from_fn(w, h, |u, v| grown[v * w + u])
}

/// The mask as an 8-bit image, 255 inside and 0 outside (the motion estimator's support).
pub fn mask_to_gray(mask: &SupportMask) -> GrayImage {
    let (w, h) = mask.dimensions();
    Image::from_fn(w, h, |u, v| if mask.at(u, v) { 255 } else { 0 })
}

/// Moves a support mask with an estimated image motion: pixel `p` of the new mask is set when
/// `p - d(p)` (rounded) is set in the old one, with `d(p)` the displacement in pixels from
/// the first image to the second.
///
/// Using `d` at the new position instead of the old is exact for a translation and a
/// first-order approximation otherwise (the displacements between video images are a few
/// pixels). Pixels mapping outside the old mask's image are left unset.
pub fn transport_mask(mask: &SupportMask, displacement: impl Fn(f64, f64) -> (f64, f64)) -> SupportMask {
    let (w, h) = mask.dimensions();
    Image::from_fn(w, h, |u, v| {
        let (du, dv) = displacement(u as f64, v as f64);
        let (su, sv) = ((u as f64 - du).round(), (v as f64 - dv).round());
        su >= 0.0 && sv >= 0.0 && mask.get(su as usize, sv as usize).unwrap_or(false)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest 8-connected component as first written (a flood over pixel indices,
    /// neighbours clipped at every pixel): what `largest_component` must equal.
    fn reference_largest_component(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
        let mut remaining = mask.to_vec();
        let mut best: Vec<usize> = Vec::new();
        for start in 0..w * h {
            if !remaining[start] {
                continue;
            }
            remaining[start] = false;
            let mut component = vec![start];
            let mut next = 0;
            while next < component.len() {
                let i = component[next];
                next += 1;
                let (u, v) = (i % w, i / w);
                for nv in v.saturating_sub(1)..=(v + 1).min(h - 1) {
                    for nu in u.saturating_sub(1)..=(u + 1).min(w - 1) {
                        if remaining[nv * w + nu] {
                            remaining[nv * w + nu] = false;
                            component.push(nv * w + nu);
                        }
                    }
                }
            }
            if component.len() > best.len() {
                best = component;
            }
        }
        let mut out = vec![false; w * h];
        for i in best {
            out[i] = true;
        }
        out
    }

    #[test]
    fn largest_component_equals_the_reference_flood() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 2), (13, 9), (40, 31)] {
            for density in [0.1, 0.4, 0.55, 0.9] {
                let mask: Vec<bool> = (0..w * h).map(|_| rng.gen_bool(density)).collect();
                assert_eq!(
                    largest_component(&mask, w, h),
                    reference_largest_component(&mask, w, h),
                    "{w}x{h} {density}"
                );
            }
        }
    }
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Blurred uniform noise, gray levels in roughly [40, 215]: a texture with strong local
    /// contrast, as a real textured object has.
    fn texture(w: usize, h: usize, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let raw: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..255.0)).collect();
        let mut out = vec![0.0; w * h];
        for v in 0..h {
            for u in 0..w {
                let mut s = 0.0;
                let mut n = 0.0;
                for dv in -1i64..=1 {
                    for du in -1i64..=1 {
                        let (a, b) = (u as i64 + du, v as i64 + dv);
                        if a >= 0 && b >= 0 && (a as usize) < w && (b as usize) < h {
                            s += raw[b as usize * w + a as usize];
                            n += 1.0;
                        }
                    }
                }
                out[v * w + u] = 40.0 + (s / n - 127.5) * 1.4 + 87.5;
            }
        }
        out
    }

    struct Scene {
        background: Vec<f32>,
        object: Vec<f32>,
        size: usize,
        side: usize,
    }

    impl Scene {
        fn new(size: usize, side: usize) -> Self {
            Self { background: texture(size, size, 1), object: texture(side, side, 2), size, side }
        }
        /// The image with the square's top-left corner at `(x0, y0)`, plus Gaussian noise.
        fn image(&self, x0: usize, y0: usize, noise: f64, rng: &mut ChaCha8Rng) -> GrayImage {
            let n = Normal::new(0.0, noise.max(1e-12)).unwrap();
            GrayImage::from_fn(self.size, self.size, |u, v| {
                let inside = (x0..x0 + self.side).contains(&u) && (y0..y0 + self.side).contains(&v);
                let g = if inside {
                    self.object[(v - y0) * self.side + (u - x0)]
                } else {
                    self.background[v * self.size + u]
                };
                let g = f64::from(g) + if noise > 0.0 { n.sample(rng) } else { 0.0 };
                g.round().clamp(0.0, 255.0) as u8
            })
        }
        fn in_square(&self, u: usize, v: usize, x0: usize, y0: usize) -> bool {
            (x0..x0 + self.side).contains(&u) && (y0..y0 + self.side).contains(&v)
        }
    }

    #[test]
    fn mask_covers_the_union_of_the_moved_square_and_centroid_is_its_centre() {
        let scene = Scene::new(256, 60);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &(noise, (dx, dy)) in &[(0.0, (6usize, 4usize)), (2.0, (3, 5)), (2.0, (1, 0))] {
            let (x0, y0) = (80, 90);
            let i1 = scene.image(x0, y0, noise, &mut rng);
            let i2 = scene.image(x0 + dx, y0 + dy, noise, &mut rng);
            let found = detect_moving_object(&i1, &i2, &DetectionParameters::default()).unwrap().unwrap();
            let mask = found.mask();
            // The 3x3 mean spreads the change by one pixel around the footprints: the mask
            // must cover the union and stay within it grown by 2 px.
            let grown = |u: usize, v: usize, x: usize, y: usize| {
                (x.saturating_sub(2)..x + scene.side + 2).contains(&u)
                    && (y.saturating_sub(2)..y + scene.side + 2).contains(&v)
            };
            let (mut covered, mut stray, mut expected) = (0usize, 0usize, 0usize);
            let (mut eu, mut ev) = (0.0, 0.0);
            for v in 0..256 {
                for u in 0..256 {
                    let e = scene.in_square(u, v, x0, y0) || scene.in_square(u, v, x0 + dx, y0 + dy);
                    let near = grown(u, v, x0, y0) || grown(u, v, x0 + dx, y0 + dy);
                    let m = mask.at(u, v);
                    covered += usize::from(e && m);
                    stray += usize::from(m && !near);
                    if e {
                        expected += 1;
                        eu += u as f64;
                        ev += v as f64;
                    }
                }
            }
            // Along the edges parallel to the motion only the object's own texture changes,
            // and a 1-px shift leaves a few of those pixels under the threshold.
            let recall = covered as f64 / expected as f64;
            assert!(recall > 0.975, "noise {noise}, shift ({dx},{dy}): covers {recall} of the union");
            assert_eq!(stray, 0, "noise {noise}, shift ({dx},{dy}): pixels away from the square");
            let g = found.centre_of_gravity();
            let (eu, ev) = (eu / expected as f64, ev / expected as f64);
            assert!((g.u - eu).abs() < 1.0 && (g.v - ev).abs() < 1.0, "{g:?} vs ({eu}, {ev})");
            // The union's centre is half the shift behind the new square's centre.
            let (nu, nv) = ((x0 + dx) as f64 + 29.5, (y0 + dy) as f64 + 29.5);
            assert!((eu - (nu - dx as f64 / 2.0)).abs() < 1e-9 && (ev - (nv - dy as f64 / 2.0)).abs() < 1e-9);
            assert_eq!(found.area(), mask.as_slice().iter().filter(|&&m| m).count());
        }
    }

    #[test]
    fn a_small_distant_change_does_not_win_over_the_object() {
        let scene = Scene::new(128, 30);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let i1 = scene.image(20, 20, 0.0, &mut rng);
        let mut i2 = scene.image(23, 21, 0.0, &mut rng);
        for v in 100..106 {
            for u in 100..106 {
                i2.set(u, v, 255 - i2.at(u, v));
            }
        }
        let found = detect_moving_object(&i1, &i2, &DetectionParameters::default()).unwrap().unwrap();
        let [u0, v0, u1, v1] = found.bounding_box();
        assert!(u0 >= 18 && v0 >= 18 && u1 <= 55 && v1 <= 53, "{:?}", found.bounding_box());
        assert!(found.changed_pixels() > found.area() / 2);
    }

    #[test]
    fn nothing_moved_is_none_and_noise_stays_under_the_threshold() {
        let scene = Scene::new(96, 20);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let i1 = scene.image(30, 30, 2.0, &mut rng);
        let i2 = scene.image(30, 30, 2.0, &mut rng);
        let p = DetectionParameters::default();
        assert_eq!(detect_moving_object(&i1, &i1, &p).unwrap(), None);
        assert_eq!(detect_moving_object(&i1, &i2, &p).unwrap(), None);
        // A region under min_area is no moving object either.
        let mut i3 = i1.clone();
        i3.set(50, 50, 255);
        i3.set(51, 50, 255);
        let strict = DetectionParameters { min_area: 100, ..p };
        assert_eq!(detect_moving_object(&i1, &i3, &strict).unwrap(), None);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = GrayImage::new(32, 32);
        let b = GrayImage::new(32, 31);
        let p = DetectionParameters::default();
        assert!(matches!(detect_moving_object(&a, &b, &p), Err(Error::SizeMismatch { .. })));
        let tiny = GrayImage::new(2, 2);
        assert!(matches!(detect_moving_object(&tiny, &tiny, &p), Err(Error::SizeMismatch { .. })));
        for t in [f32::NAN, -1.0, f32::INFINITY] {
            let bad = DetectionParameters { threshold: t, ..p };
            assert!(matches!(detect_moving_object(&a, &a, &bad), Err(Error::InvalidParameter { .. })));
        }
    }

    #[test]
    fn threshold_is_on_the_three_by_three_mean() {
        // A single pixel changing by 90 moves each 3x3 mean around it by exactly 10.
        let a = GrayImage::filled(16, 16, 100);
        let mut b = a.clone();
        b.set(8, 8, 190);
        let p = DetectionParameters { closing_radius: 0, fill_holes: false, min_area: 1, threshold: 9.9 };
        let found = detect_moving_object(&a, &b, &p).unwrap().unwrap();
        assert_eq!(found.area(), 9);
        assert_eq!(found.bounding_box(), [7, 7, 9, 9]);
        let at_ten = DetectionParameters { threshold: 10.0, ..p };
        assert_eq!(detect_moving_object(&a, &b, &at_ten).unwrap(), None);
        // Borders are replicated: a change in the corner pixel counts 4 times in its own mean.
        let mut c = a.clone();
        c.set(0, 0, 123); // 23 * 4 / 9 = 10.2
        let corner = detect_moving_object(&a, &c, &at_ten).unwrap().unwrap();
        assert!(corner.mask().at(0, 0));
    }

    #[test]
    fn packed_closing_matches_the_definition() {
        // Closing with a clipped window, written out pixel by pixel.
        let naive = |m: &[bool], w: usize, h: usize, r: usize, grow: bool| -> Vec<bool> {
            let mut out = vec![false; w * h];
            for v in 0..h {
                for u in 0..w {
                    let mut any = false;
                    let mut all = true;
                    for nv in v.saturating_sub(r)..=(v + r).min(h - 1) {
                        for nu in u.saturating_sub(r)..=(u + r).min(w - 1) {
                            any |= m[nv * w + nu];
                            all &= m[nv * w + nu];
                        }
                    }
                    out[v * w + u] = if grow { any } else { all };
                }
            }
            out
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for &(w, h, r) in &[(70usize, 33usize, 2usize), (64, 20, 1), (130, 17, 3), (5, 5, 4)] {
            let m: Vec<bool> = (0..w * h).map(|_| rng.gen_bool(0.2)).collect();
            let expected = naive(&naive(&m, w, h, r, true), w, h, r, false);
            assert_eq!(close(&m, w, h, r), expected, "{w}x{h}, r = {r}");
        }
    }

    #[test]
    fn transported_mask_follows_a_translation() {
        let mask = SupportMask::from_fn(40, 40, |u, v| (10..20).contains(&u) && (5..15).contains(&v));
        let moved = transport_mask(&mask, |_, _| (3.2, -1.9));
        let expected = SupportMask::from_fn(40, 40, |u, v| (13..23).contains(&u) && (3..13).contains(&v));
        assert_eq!(moved, expected);
        let eroded = erode_mask(&mask, 2);
        let inner = SupportMask::from_fn(40, 40, |u, v| (12..18).contains(&u) && (7..13).contains(&v));
        assert_eq!(eroded, inner);
        let gray = mask_to_gray(&mask);
        assert_eq!((gray.at(10, 5), gray.at(9, 5)), (255, 0));
    }
}
