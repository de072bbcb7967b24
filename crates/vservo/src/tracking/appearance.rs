//! The object's appearance, learnt while the track is confident and kept beside its motion:
//! a check at every frame that the support still looks like the object, and the search that
//! takes the same object back after a loss.
//!
//! # The model: a template warped by the integrated motion
//!
//! Three kinds were weighed. A gray-level *histogram* ignores where the levels are: a
//! textured post, the background behind the object and the object itself share much of one
//! histogram on a photograph, so it tells them apart worst, and the tracker's images are gray.
//! A *discriminative correlation filter* (MOSSE, KCF, CSRT) learns a template and its
//! background together and is the peers' own method; it needs FFTs over a window around the
//! object at every frame, a cost the motion tracker does not otherwise pay, and it assumes a
//! translation of the window that the support transport already measures better. The
//! *template warped by the integrated motion* costs one pass over the support: the tracker
//! already integrates the object's centre `s` and composes its motion models, so the
//! template lives in the grid of the track's first frame and is warped for free: pixel `p` of
//! the current frame is read at `q = s0 + L⁻¹ (p - s)`, `L` the composed models' linear part
//! (the object's turn and change of size; a translated template decorrelated from a turning,
//! scaling object within 8 frames).
//!
//! Each pixel `q` of the template holds a mean `μ(q)` and the variance `σ²(q)` of what was
//! seen there around it (exponential forgetting, rate `α`), learnt only at frames whose score
//! confirms the object:
//!
//! ```text
//! μ(q) ← μ(q) + α (I_k(p) - μ(q)),      σ²(q) ← (1 - α) σ²(q) + α (I_k(p) - μ(q))²
//! w(q) = σ0² / (σ0² + σ²(q))            σ0 = the smallest contrast judged (gray levels)
//! score = weighted correlation of I_k(p) and μ(q) over the support, weights w(q)
//! ```
//!
//! The normalized correlation is blind to a change of gain and offset (light); the weights
//! make the model that of the object's *stable* part: a swinging limb or background at the
//! support's rim changes at every frame, its variance grows and its weight falls, so a walker
//! is judged by its torso. A support that follows a still region (an occluding post, the
//! background the object left) keeps a good motion fit but loses the correlation with the
//! object's template: after `patience` frames under `min_score` the track is lost, with
//! [`LossReason::AppearanceLost`](super::LossReason::AppearanceLost). A support with too little
//! contrast (`< σ0`) or too few known pixels is not judged: the correlation would be noise.
//!
//! # Re-acquisition
//!
//! At each confirmed frame the template's pixels are kept as a patch, offsets from the
//! reported centre. After a loss the patch is searched for, from the centre predicted by the
//! last confirmed velocity, in a window that widens with the frames since (near the
//! prediction first, then wider); and around the moving region differencing finds. The track
//! is taken back only where the score reaches `reacquire_score`: the same object, not the
//! first thing that moves. After `memory_frames` frames without it, any moving object is
//! taken again (the object has gone).

use crate::camera::PixelPoint;
use crate::detection::SupportMask;
use crate::image::{GrayImage, Image};

/// The appearance model's options (see the [module](self)'s note).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppearanceModel {
    /// Score under which the support no longer looks like the object.
    pub min_score: f64,
    /// Frames in a row under `min_score` before the track is lost.
    pub patience: usize,
    /// Score from which a frame confirms the object: the template learns from it.
    pub learn_score: f64,
    /// Learning rate `α` of the template, in `(0, 1]`.
    pub learning_rate: f32,
    /// Smallest contrast judged, `σ0` (gray levels): flatter supports are not judged.
    pub min_contrast: f32,
    /// Score a candidate must reach to be taken back after a loss.
    pub reacquire_score: f64,
    /// Frames after a loss during which only the same object is taken back.
    pub memory_frames: usize,
    /// Search radius around the predicted centre at the first frame after a loss (pixels).
    pub search_radius: usize,
    /// Widening of the search per frame since the loss (pixels).
    pub search_growth: f64,
    /// Largest search radius (pixels).
    pub max_search_radius: usize,
    /// Smallest share of the support following the object's motion (not the background's nor
    /// another object's, see [`LossCriteria::min_visible_share`](super::LossCriteria::min_visible_share))
    /// for a frame to be learnt from: a support partly hidden shows what hides it, and the
    /// template kept for a search after a loss would be of that (it was on the `post` preset,
    /// and the walker coming back was not found again). 0 (learnt whatever the share) in the
    /// video configuration: on `vtest.avi` the share is under 0.75 on people who are not
    /// hidden, and the template was not learnt (BENCHMARKS.md, "Tracker, round 3").
    pub min_learn_visible_share: f64,
}

impl Default for AppearanceModel {
    /// Lost under 0.5 for 2 frames, learnt from 0.7 at rate 0.1, contrast 4 gray levels, taken
    /// back from 0.7 during 250 frames, searched from 8 px widening 3 px a frame up to 64 px,
    /// learnt while at least 75 % of the support follows the object's motion.
    fn default() -> Self {
        Self {
            min_score: 0.5,
            patience: 2,
            learn_score: 0.7,
            learning_rate: 0.1,
            min_contrast: 4.0,
            reacquire_score: 0.7,
            memory_frames: 250,
            search_radius: 8,
            search_growth: 3.0,
            max_search_radius: 64,
            min_learn_visible_share: 0.75,
        }
    }
}

/// Weighted sums of a correlation.
#[derive(Debug, Default, Clone, Copy)]
struct Sums {
    w: f64,
    x: f64,
    y: f64,
    xx: f64,
    yy: f64,
    xy: f64,
    n: usize,
}

impl Sums {
    fn add(&mut self, x: f32, y: f32, w: f32) {
        let (x, y, w) = (f64::from(x), f64::from(y), f64::from(w));
        self.w += w;
        self.x += w * x;
        self.y += w * y;
        self.xx += w * x * x;
        self.yy += w * y * y;
        self.xy += w * x * y;
        self.n += 1;
    }

    /// The weighted correlation, and the template's (`y`) weighted standard deviation.
    fn correlation(&self) -> Option<(f64, f64)> {
        if self.w <= 0.0 || self.n < 2 {
            return None;
        }
        let (mx, my) = (self.x / self.w, self.y / self.w);
        let vx = (self.xx / self.w - mx * mx).max(0.0);
        let vy = (self.yy / self.w - my * my).max(0.0);
        let c = self.xy / self.w - mx * my;
        let d = (vx * vy).sqrt();
        Some((if d > 0.0 { c / d } else { 0.0 }, vy.sqrt()))
    }
}

/// One pixel of a patch: its offset from the object's centre (pixels), the template's mean
/// and weight there.
#[derive(Debug, Clone, Copy)]
pub(super) struct PatchPixel {
    du: i32,
    dv: i32,
    mean: f32,
    weight: f32,
}

/// The template of a track, in the grid of its first frame.
#[derive(Debug, Clone)]
pub(super) struct Template {
    mean: Vec<f32>,
    variance: Vec<f32>,
    /// Frames in a row under the smallest score.
    pub below: usize,
    /// Whether a frame was judged yet.
    judged_once: bool,
    /// The patch of the last confirmed frame, offsets from its reported centre.
    pub patch: Vec<PatchPixel>,
    /// Pairs `(index in the current frame, index in the first frame)` of this frame.
    pairs: Vec<(usize, usize)>,
}

impl Template {
    /// An empty template for images of `(w, h)`.
    pub fn new(w: usize, h: usize) -> Self {
        Self {
            mean: vec![f32::NAN; w * h],
            variance: vec![0.0; w * h],
            below: 0,
            judged_once: false,
            patch: Vec::new(),
            pairs: Vec::new(),
        }
    }

    /// A template for a track starting at `centre` whose first frame shows `patch`'s object.
    pub fn from_patch(
        w: usize,
        h: usize,
        patch: &[PatchPixel],
        centre: PixelPoint,
        model: &AppearanceModel,
    ) -> Self {
        let mut t = Self::new(w, h);
        let s0 = model.min_contrast * model.min_contrast;
        let (cu, cv) = (centre.u.round() as i64, centre.v.round() as i64);
        for p in patch {
            let (u, v) = (cu + i64::from(p.du), cv + i64::from(p.dv));
            if u >= 0 && v >= 0 && (u as usize) < w && (v as usize) < h {
                let i = v as usize * w + u as usize;
                t.mean[i] = p.mean;
                t.variance[i] = s0 * (1.0 / p.weight.max(1e-3) - 1.0);
            }
        }
        t.patch = patch.to_vec();
        t.judged_once = !patch.is_empty();
        t
    }

    /// Scores the support of the current frame against the template and learns from it
    /// when the score confirms the object (or, before any frame was judged, cannot judge
    /// it). `to_first` maps a pixel of the current frame to the first frame's. `None`: not
    /// judged (too flat, too little known).
    ///
    /// Once a frame was judged, a support that falls where the template knows too little
    /// counts as not looking like the object, and nothing is learnt from it: learning from it
    /// would make the template that of whatever the support now covers (it did on the `post`
    /// preset: 99 frames on the post).
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        image: &GrayImage,
        support: &SupportMask,
        bbox: Option<[usize; 4]>,
        to_first: impl Fn(f64, f64) -> Option<(usize, usize)>,
        centre: PixelPoint,
        model: &AppearanceModel,
        visible: f64,
    ) -> Option<f64> {
        let w = image.width();
        self.pairs.clear();
        if let Some([u0, v0, u1, v1]) = bbox {
            for v in v0..=v1 {
                for (u, &m) in support.row(v)[u0..=u1].iter().enumerate() {
                    if let (true, Some((qu, qv))) = (m, to_first((u0 + u) as f64, v as f64)) {
                        self.pairs.push((v * w + u0 + u, qv * w + qu));
                    }
                }
            }
        }
        let s0 = model.min_contrast * model.min_contrast;
        let mut sums = Sums::default();
        for &(p, q) in &self.pairs {
            let t = self.mean[q];
            if !t.is_nan() {
                sums.add(f32::from(image.as_slice()[p]), t, s0 / (s0 + self.variance[q]));
            }
        }
        let known = sums.n >= 20 && 4 * sums.n >= self.pairs.len();
        let score = match sums.correlation() {
            Some((r, contrast)) if known && contrast >= f64::from(model.min_contrast) => Some(r),
            _ => None,
        };
        let unknown = !known && self.judged_once;
        let seen = visible >= model.min_learn_visible_share;
        if seen && score.map_or(!self.judged_once, |s| s >= model.learn_score) {
            self.learn(image, model, s0);
            if score.is_some() {
                self.keep_patch(w, centre, s0);
            }
        }
        self.judged_once |= score.is_some();
        self.below = match score {
            Some(s) if s < model.min_score => self.below + 1,
            None if unknown => self.below + 1,
            _ => 0,
        };
        score
    }

    fn learn(&mut self, image: &GrayImage, model: &AppearanceModel, s0: f32) {
        let a = model.learning_rate;
        for &(p, q) in &self.pairs {
            let x = f32::from(image.as_slice()[p]);
            let m = &mut self.mean[q];
            if m.is_nan() {
                *m = x;
                self.variance[q] = s0;
            } else {
                let d = x - *m;
                *m += a * d;
                self.variance[q] = (1.0 - a) * self.variance[q] + a * d * d;
            }
        }
    }

    /// The template's known pixels of this frame as a patch around `centre`.
    fn keep_patch(&mut self, w: usize, centre: PixelPoint, s0: f32) {
        let (cu, cv) = (centre.u.round() as i64, centre.v.round() as i64);
        self.patch.clear();
        for &(p, q) in &self.pairs {
            let mean = self.mean[q];
            if !mean.is_nan() {
                let (u, v) = ((p % w) as i64, (p / w) as i64);
                let weight = s0 / (s0 + self.variance[q]);
                self.patch.push(PatchPixel { du: (u - cu) as i32, dv: (v - cv) as i32, mean, weight });
            }
        }
    }
}

/// The object a lost track leaves behind, searched for until it is found again or forgotten.
#[derive(Debug, Clone)]
pub(super) struct LostObject {
    /// The patch of its last confirmed frame.
    pub patch: Vec<PatchPixel>,
    /// Where it is predicted to be now (pixels).
    pub predicted: PixelPoint,
    /// Its image velocity at its last confirmed frame (pixels/s).
    pub velocity: (f64, f64),
    /// Frames since then.
    pub frames: usize,
    /// The robust scales of its track's last frames (the usual scale a track taken back on
    /// it starts from: its residuals are the same object's).
    pub scales: std::collections::VecDeque<f64>,
}

impl LostObject {
    /// Moves the prediction on by one frame of `dt` seconds, and by the background's
    /// displacement `background` there (a moving camera).
    pub fn advance(&mut self, dt: f64, background: (f64, f64), (w, h): (usize, usize)) {
        let p = &mut self.predicted;
        p.u = (p.u + self.velocity.0 * dt + background.0).clamp(0.0, w as f64 - 1.0);
        p.v = (p.v + self.velocity.1 * dt + background.1).clamp(0.0, h as f64 - 1.0);
        self.frames += 1;
    }

    /// The search radius now.
    pub fn radius(&self, model: &AppearanceModel) -> usize {
        let r = model.search_radius as f64 + model.search_growth * self.frames as f64;
        (r as usize).min(model.max_search_radius)
    }

    /// The best centre within `radius` of `around` and its score, searched every third
    /// pixel with at most 128 of the patch's pixels, then refined at every pixel with all of it.
    pub fn search(&self, image: &GrayImage, around: PixelPoint, radius: usize) -> Option<(PixelPoint, f64)> {
        let (cu, cv) = (around.u.round() as i64, around.v.round() as i64);
        let r = radius as i64;
        let sparse: Vec<PatchPixel> =
            self.patch.iter().copied().step_by(self.patch.len().div_ceil(128).max(1)).collect();
        let mut best: Option<((i64, i64), f64)> = None;
        let consider = |u: i64, v: i64, patch: &[PatchPixel], best: &mut Option<((i64, i64), f64)>| {
            if let Some(s) = patch_score(image, patch, u, v) {
                if best.is_none_or(|(_, b)| s > b) {
                    *best = Some(((u, v), s));
                }
            }
        };
        for v in (cv - r..=cv + r).step_by(3) {
            for u in (cu - r..=cu + r).step_by(3) {
                consider(u, v, &sparse, &mut best);
            }
        }
        let ((bu, bv), _) = best?;
        let mut fine = None;
        for v in bv - 2..=bv + 2 {
            for u in bu - 2..=bu + 2 {
                consider(u, v, &self.patch, &mut fine);
            }
        }
        fine.map(|((u, v), s)| (PixelPoint::new(u as f64, v as f64), s))
    }

    /// The patch's pixels placed at `centre`, inside the image, as a mask.
    pub fn mask_at(&self, centre: PixelPoint, (w, h): (usize, usize)) -> SupportMask {
        let mut mask: SupportMask = Image::filled(w, h, false);
        let (cu, cv) = (centre.u.round() as i64, centre.v.round() as i64);
        for p in &self.patch {
            let (u, v) = (cu + i64::from(p.du), cv + i64::from(p.dv));
            if u >= 0 && v >= 0 && (u as usize) < w && (v as usize) < h {
                mask.set(u as usize, v as usize, true);
            }
        }
        mask
    }
}

/// The weighted correlation of `patch` placed at `(cu, cv)` with `image`, if at least half
/// its weight falls inside the image and it has contrast.
fn patch_score(image: &GrayImage, patch: &[PatchPixel], cu: i64, cv: i64) -> Option<f64> {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let (mut sums, mut total) = (Sums::default(), 0.0f64);
    for p in patch {
        total += f64::from(p.weight);
        let (u, v) = (cu + i64::from(p.du), cv + i64::from(p.dv));
        if u >= 0 && v >= 0 && u < w && v < h {
            sums.add(f32::from(image.as_slice()[(v * w + u) as usize]), p.mean, p.weight);
        }
    }
    if sums.w < 0.5 * total {
        return None;
    }
    sums.correlation().filter(|&(_, contrast)| contrast >= 1.0).map(|(r, _)| r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_patch_is_found_where_it_is_and_nowhere_else() {
        // Value noise: hashed levels on a 4-pixel grid, interpolated (a texture correlated
        // over a few pixels, as a photograph's).
        let level = |i: usize, j: usize| ((i * 7919 + j * 104_729) ^ (i * j * 31)) % 200;
        let texture = |u: usize, v: usize| {
            let (i, j, fu, fv) = (u / 4, v / 4, (u % 4) as f64 / 4.0, (v % 4) as f64 / 4.0);
            let l = |a, b| level(a, b) as f64;
            let top = l(i, j) * (1.0 - fu) + l(i + 1, j) * fu;
            let bottom = l(i, j + 1) * (1.0 - fu) + l(i + 1, j + 1) * fu;
            (28.0 + top * (1.0 - fv) + bottom * fv) as u8
        };
        let image = GrayImage::from_fn(120, 100, |u, v| {
            if (50..80).contains(&u) && (40..70).contains(&v) {
                texture(u - 50, v - 40)
            } else {
                texture(v + 7, u + 3)
            }
        });
        let patch: Vec<PatchPixel> = (0..30)
            .flat_map(|b| (0..30).map(move |a| (a, b)))
            .map(|(a, b)| PatchPixel {
                du: a - 15,
                dv: b - 15,
                mean: f32::from(texture(a as usize, b as usize)),
                weight: 1.0,
            })
            .collect();
        let lost = LostObject {
            patch,
            predicted: PixelPoint::new(58.0, 50.0),
            velocity: (0.0, 0.0),
            frames: 0,
            scales: Default::default(),
        };
        let (c, s) = lost.search(&image, lost.predicted, 12).unwrap();
        assert_eq!((c.u, c.v), (65.0, 55.0));
        assert!(s > 0.99, "{s}");
        // Elsewhere the other texture scores low.
        let (_, s) = lost.search(&image, PixelPoint::new(25.0, 25.0), 6).unwrap();
        assert!(s < 0.5, "{s}");
    }
}
