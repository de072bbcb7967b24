//! Known answers, robustness and failures of the 2-D motion estimator (issue 6), on
//! procedural textures (always) and on the photos of `../shared/data` (when present).
//!
//! Every pair is sampled exactly from a continuous image under a known motion, plus
//! Gaussian noise σ = 2 and 8-bit rounding; the measure is the mean end-point error (EPE)
//! over the whole frame between the estimated and the true displacement fields.

use std::path::PathBuf;

use vservo::image::{GrayImage, GrayImageF32};
use vservo::motion::synthetic::{add_noise, invert, SineTexture};
use vservo::motion::{MotionConfig, MotionEstimator, MotionFailure, MotionModel, MotionModelKind};
use vservo::Error;

use MotionModelKind::{Affine, Constant, Quadratic};

// ---------------------------------------------------------------------------------------
// Continuous test images.

/// A continuous image: procedural sinusoids, or a photo interpolated by a Gaussian kernel
/// (`T(x) = Σ_s photo(s) G(s - x) / Σ_s G(s - x)`, a smooth function known everywhere, so
/// both images of a pair are exact samples of the same scene).
enum Scene {
    Sines(SineTexture),
    Photo { name: String, width: usize, height: usize, data: Vec<f32> },
}

impl Scene {
    fn name(&self) -> String {
        match self {
            Scene::Sines(_) => "procedural".into(),
            Scene::Photo { name, .. } => name.clone(),
        }
    }

    /// The image of `w × h` pixels whose pixel `q` shows the scene point `source(q)`
    /// (output pixel coordinates; photos are mapped by a scale that fits them).
    fn render(&self, w: usize, h: usize, source: impl Fn(f64, f64) -> (f64, f64)) -> GrayImageF32 {
        match self {
            Scene::Sines(t) => t.render_with(w, h, source),
            Scene::Photo { width, height, data, .. } => {
                let (sw, sh) = (*width as f64, *height as f64);
                let s = ((sw - 24.0) / w as f64).min((sh - 24.0) / h as f64).min(2.0);
                let (ou, ov) =
                    ((sw - 1.0 - s * (w as f64 - 1.0)) / 2.0, (sh - 1.0 - s * (h as f64 - 1.0)) / 2.0);
                let sigma = (0.8 * s).max(0.7);
                let r = (3.0 * sigma).ceil() as i64;
                GrayImageF32::from_fn(w, h, |u, v| {
                    let (pu, pv) = source(u as f64, v as f64);
                    let (x, y) = (ou + s * pu, ov + s * pv);
                    let (cx, cy) = (x.round() as i64, y.round() as i64);
                    let (mut acc, mut norm) = (0.0, 0.0);
                    let g = |d: f64| (-d * d / (2.0 * sigma * sigma)).exp();
                    let wx: Vec<f64> = (cx - r..=cx + r).map(|i| g(i as f64 - x)).collect();
                    for j in cy - r..=cy + r {
                        let wy = g(j as f64 - y);
                        let jj = j.clamp(0, *height as i64 - 1) as usize;
                        for (i, &wxi) in (cx - r..=cx + r).zip(&wx) {
                            let ii = i.clamp(0, *width as i64 - 1) as usize;
                            acc += wxi * wy * f64::from(data[jj * width + ii]);
                            norm += wxi * wy;
                        }
                    }
                    (acc / norm) as f32
                })
            }
        }
    }
}

fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("VSERVO_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    dir.is_dir().then_some(dir)
}

const PHOTOS: [&str; 5] = ["astronaut.png", "coffee.png", "grass.png", "brick.png", "hubble_deep_field.jpg"];

/// The photos of the shared data folder, or none (with a note) when it is absent.
fn photos() -> Vec<Scene> {
    let Some(dir) = data_dir() else {
        println!("note: ../shared/data not found, photo checks skipped (procedural ones run)");
        return Vec::new();
    };
    PHOTOS
        .iter()
        .filter_map(|name| {
            let img = image::open(dir.join(name)).ok()?.to_luma8();
            let (w, h) = img.dimensions();
            Some(Scene::Photo {
                name: name.to_string(),
                width: w as usize,
                height: h as usize,
                data: img.into_raw().into_iter().map(f32::from).collect(),
            })
        })
        .collect()
}

fn procedural(seed: u64) -> Scene {
    Scene::Sines(SineTexture::new(seed, 40, 0.2, 35.0))
}

/// Image pair: image 1 the scene, image 2 the scene moved by `truth`; noise σ = 2, 8 bits.
fn pair(scene: &Scene, w: usize, h: usize, truth: &MotionModel, seed: u64) -> (GrayImage, GrayImage) {
    let mut a = scene.render(w, h, |u, v| (u, v));
    let mut b = scene.render(w, h, |u, v| invert(truth, u, v));
    add_noise(&mut a, 2.0, seed);
    add_noise(&mut b, 2.0, seed + 1000);
    (a.to_u8(), b.to_u8())
}

// ---------------------------------------------------------------------------------------
// Motions and measures.

fn centre(w: usize, h: usize) -> [f64; 2] {
    [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0]
}

/// The small similarity about the image centre: t = (1.5, -1) px, 0.01 rad, 1.01.
fn similarity(w: usize, h: usize) -> MotionModel {
    let (s, th) = (1.01f64, 0.01f64);
    let (c, sn) = (s * th.cos(), s * th.sin());
    MotionModel::new(Affine, centre(w, h), [1.5, -1.0, c - 1.0, -sn, sn, c - 1.0, 0.0, 0.0])
}

fn translation(w: usize, h: usize, tx: f64, ty: f64) -> MotionModel {
    MotionModel::new(Constant, centre(w, h), [tx, ty, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
}

/// Mean end-point error over the frame between an estimate and a true displacement field.
fn epe(estimate: &MotionModel, truth: impl Fn(f64, f64) -> (f64, f64), w: usize, h: usize) -> f64 {
    let mut sum = 0.0;
    for v in 0..h {
        for u in 0..w {
            let (a, b) = estimate.displacement(u as f64, v as f64);
            let (c, d) = truth(u as f64, v as f64);
            sum += (a - c).hypot(b - d);
        }
    }
    sum / (w * h) as f64
}

fn estimate(
    kind: MotionModelKind,
    illumination: bool,
    i1: &GrayImage,
    i2: &GrayImage,
) -> vservo::Result<vservo::motion::MotionEstimate> {
    let mut config = MotionConfig::new(kind);
    config.illumination = illumination;
    MotionEstimator::new(config)?.estimate(i1, i2, None, None)
}

// ---------------------------------------------------------------------------------------
// Accuracy.

/// EPE ≤ 0.015 px at 256x256 and ≤ 0.005 px at 640x480, all three models (the constant
/// model on the similarity's translation alone).
fn check_accuracy(scene: &Scene, seed: u64) {
    for (w, h, bound) in [(256, 256, 0.015), (640, 480, 0.005)] {
        for kind in [Constant, Affine, Quadratic] {
            let truth = if kind == Constant { translation(w, h, 1.5, -1.0) } else { similarity(w, h) };
            let (i1, i2) = pair(scene, w, h, &truth, seed);
            let r = estimate(kind, false, &i1, &i2).unwrap_or_else(|e| panic!("{}: {e}", scene.name()));
            let err = epe(r.model(), |u, v| truth.displacement(u, v), w, h);
            println!(
                "accuracy {:<22} {w}x{h} {:<9} EPE {err:.5} px (bound {bound}), {} passes ({:?} per level), support {:.3}",
                scene.name(),
                kind.name(),
                r.passes(),
                (0..r.levels()).map(|l| r.passes_at_level(l)).collect::<Vec<_>>(),
                r.support_share()
            );
            assert!(r.converged(), "{} {w}x{h} {kind:?} did not converge", scene.name());
            assert!(err <= bound, "{} {w}x{h} {kind:?}: EPE {err} > {bound}", scene.name());
        }
    }
}

#[test]
fn similarity_on_procedural_textures() {
    check_accuracy(&procedural(11), 1);
    check_accuracy(&procedural(12), 2);
}

#[test]
fn similarity_on_photos() {
    for (i, scene) in photos().iter().enumerate() {
        check_accuracy(scene, 10 + i as u64);
    }
}

/// The bias of bilinear interpolation (`motion/interpolation_bias.rs`): a translation of
/// fractional part `f` is overestimated by about `f (1 - f) (1 - 2 f) / 6 · Σ I''² / Σ I'²`,
/// ±0.011 px on a texture with energy up to 0.45 cycles/px. Noise-free pairs at ten
/// fractions, affine estimates at the centre: without the correction the error follows that
/// shape (above 0.008 px at `f = 0.25` and `0.75`, with opposite signs); with it every error
/// is under 0.004 px (measured: at most 0.0034, where the y fraction is near 0.3; 0.0017
/// under a small rotation and scaling).
#[test]
fn the_interpolation_bias_is_removed() {
    let (w, h) = (96, 96);
    let c = [47.5, 47.5];
    let texture = SineTexture::new(3, 40, 0.45, 35.0);
    let i1 = texture.render_with(w, h, |u, v| (u, v)).to_u8();
    let measure = |correction: bool, d: f64, affine: bool| {
        let a = if affine { [0.004, -0.006, 0.006, 0.004] } else { [0.0; 4] };
        let truth = MotionModel::new(Affine, c, [d, 0.37 * d, a[0], a[1], a[2], a[3], 0.0, 0.0]);
        let i2 = texture.render_with(w, h, |u, v| invert(&truth, u, v)).to_u8();
        let mut config = MotionConfig::new(Affine);
        config.interpolation_bias_correction = correction;
        let r = MotionEstimator::new(config).unwrap().estimate(&i1, &i2, None, None).unwrap();
        let (ex, ey) = r.model().displacement(c[0], c[1]);
        let (tx, ty) = truth.displacement(c[0], c[1]);
        (ex - tx, ey - ty)
    };
    let (plus, _) = measure(false, 0.25, false);
    let (minus, _) = measure(false, 0.75, false);
    assert!(plus > 0.008 && minus < -0.008, "uncorrected: {plus:+.4} at 0.25, {minus:+.4} at 0.75");
    for affine in [false, true] {
        for k in 0..10 {
            let d = 0.05 + 0.1 * f64::from(k);
            let (ex, ey) = measure(true, d, affine);
            assert!(
                ex.abs() < 0.004 && ey.abs() < 0.004,
                "d {d} affine {affine}: error ({ex:+.4}, {ey:+.4}) px"
            );
        }
    }
}

/// A plane seen by a moving camera: the displacement of a homography (about the centre)
/// `x' = (A x + t) / (1 + g x + h y)`, whose second-order terms are `q1 ≈ -g, q2 ≈ -h`.
fn check_homography(scene: &Scene, w: usize, h: usize) {
    let (g, hh) = (1.5e-4, -1.0e-4);
    let c = centre(w, h);
    let forward = move |u: f64, v: f64| {
        let (x, y) = (u - c[0], v - c[1]);
        let den = 1.0 + g * x + hh * y;
        let xp = (1.004 * x + 0.003 * y + 1.0) / den;
        let yp = (-0.003 * x + 1.004 * y - 0.5) / den;
        (xp - x, yp - y)
    };
    // Image 2 at q shows the scene point p with p + d(p) = q (fixed point).
    let inverse = move |u: f64, v: f64| {
        let (mut pu, mut pv) = (u, v);
        for _ in 0..50 {
            let (dx, dy) = forward(pu, pv);
            (pu, pv) = (u - dx, v - dy);
        }
        (pu, pv)
    };
    let mut a = scene.render(w, h, |u, v| (u, v));
    let mut b = scene.render(w, h, inverse);
    add_noise(&mut a, 2.0, 5);
    add_noise(&mut b, 2.0, 6);
    let (i1, i2) = (a.to_u8(), b.to_u8());
    let quad = estimate(Quadratic, false, &i1, &i2).unwrap();
    let affine = estimate(Affine, false, &i1, &i2).unwrap();
    let m = quad.model().with_origin(c);
    let [_, _, _, _, _, _, q1, q2] = m.params();
    let e_quad = epe(quad.model(), forward, w, h);
    let e_affine = epe(affine.model(), forward, w, h);
    println!(
        "homography {:<22} {w}x{h}: q1 {q1:.4e} (≈ {:.4e}), q2 {q2:.4e} (≈ {:.4e}), EPE quadratic {e_quad:.4} px, affine {e_affine:.4} px",
        scene.name(),
        -g,
        -hh
    );
    // First-order truth: q1 = -g(1 + a1) ≈ -g; allow 5% for the higher-order terms.
    assert!((q1 + g).abs() < 0.05 * g, "q1 = {q1}, expected ≈ {}", -g);
    assert!((q2 + hh).abs() < 0.05 * hh.abs(), "q2 = {q2}, expected ≈ {}", -hh);
    assert!(e_quad < 0.05 && e_quad * 5.0 < e_affine, "quadratic {e_quad}, affine {e_affine}");
}

#[test]
fn quadratic_terms_of_a_homography() {
    check_homography(&procedural(21), 256, 256);
    for scene in photos().iter().filter(|s| s.name().starts_with("astronaut")) {
        check_homography(scene, 256, 256);
    }
}

// ---------------------------------------------------------------------------------------
// Robustness.

/// A textured patch over 25% of the frame (half the width, half the height) moving on its
/// own by (3, -2) px: the dominant motion must stay within 0.03 px and the patch get low
/// weights. The patch shows the same scene turned by 180° (same texture statistics,
/// independent content).
fn check_independent_patch(scene: &Scene, w: usize, h: usize, cutoff_widening: bool) {
    let truth = similarity(w, h);
    let (pu0, pv0, pw, ph) = (w as f64 * 0.4, h as f64 * 0.3, w as f64 * 0.5, h as f64 * 0.5);
    let inside = move |u: f64, v: f64| u >= pu0 && u < pu0 + pw && v >= pv0 && v < pv0 + ph;
    let (mdx, mdy) = (3.0, -2.0);
    let bg1 = scene.render(w, h, |u, v| (u, v));
    let bg2 = scene.render(w, h, |u, v| invert(&truth, u, v));
    let (wf, hf) = (w as f64 - 1.0, h as f64 - 1.0);
    let fg1 = scene.render(w, h, |u, v| (wf - u, hf - v));
    let fg2 = scene.render(w, h, |u, v| (wf - (u - mdx), hf - (v - mdy)));
    let mut a =
        GrayImageF32::from_fn(
            w,
            h,
            |u, v| if inside(u as f64, v as f64) { fg1.at(u, v) } else { bg1.at(u, v) },
        );
    let mut b = GrayImageF32::from_fn(w, h, |u, v| {
        if inside(u as f64 - mdx, v as f64 - mdy) {
            fg2.at(u, v)
        } else {
            bg2.at(u, v)
        }
    });
    // What image 2 shows at p + d_background(p) for a patch pixel p: where it differs from
    // image 1 by over 10 gray levels, the pixel reveals the patch's own motion.
    let seen = scene.render(w, h, |u, v| {
        let (dx, dy) = truth.displacement(u, v);
        (wf - (u + dx - mdx), hf - (v + dy - mdy))
    });
    let revealing = |u: usize, v: usize| (seen.at(u, v) - fg1.at(u, v)).abs() > 10.0;
    add_noise(&mut a, 2.0, 7);
    add_noise(&mut b, 2.0, 8);
    let config = MotionConfig { cutoff_widening, ..MotionConfig::new(Affine) };
    let mut est = MotionEstimator::new(config).unwrap();
    let r = est.estimate(&a.to_u8(), &b.to_u8(), None, None).unwrap();
    let err = epe(r.model(), |u, v| truth.displacement(u, v), w, h);
    let weights = est.weights();
    let (mut win, mut nin, mut wout, mut nout) = (0.0, 0, 0.0, 0);
    for v in 0..h {
        for u in 0..w {
            let (x, y) = (u as f64, v as f64);
            // Interior of the patch (both frames), and well outside it.
            if inside(x - 4.0, y - 4.0) && inside(x + 4.0, y + 4.0) && revealing(u, v) {
                win += f64::from(weights.at(u, v));
                nin += 1;
            } else if !inside(x + 8.0, y + 8.0)
                && !inside(x - 8.0, y - 8.0)
                && !inside(x + 8.0, y - 8.0)
                && !inside(x - 8.0, y + 8.0)
                && u > 8
                && v > 8
                && u + 8 < w
                && v + 8 < h
            {
                wout += f64::from(weights.at(u, v));
                nout += 1;
            }
        }
    }
    let (win, wout) = (win / nin as f64, wout / nout as f64);
    println!(
        "patch {:<22} {w}x{h} widening {cutoff_widening}: EPE {err:.5} px (bound 0.03), mean weight on the patch's revealing pixels {win:.3}, outside {wout:.3}, support share {:.3}, cut-off {:.1}, {} passes, converged {}",
        scene.name(),
        r.support_share(),
        r.scale(),
        r.passes(),
        r.converged()
    );
    assert!(err <= 0.03, "{}: EPE {err}", scene.name());
    assert!(win < 0.2 && wout > 0.8, "{}: weights in {win}, out {wout}", scene.name());
}

#[test]
fn independent_patch_is_rejected() {
    // With the cut-offs widened too (`MotionConfig::cutoff_widening`): without its end at two
    // growing increments in a row, coffee's estimate was drawn 0.19 px away by the patch.
    for widening in [false, true] {
        check_independent_patch(&procedural(31), 256, 256, widening);
        check_independent_patch(&procedural(33), 640, 480, widening);
        for scene in photos() {
            check_independent_patch(&scene, 256, 256, widening);
        }
    }
}

/// +20 gray levels between the frames, with ζ estimated: EPE ≤ 0.02 px, ζ ≈ -20.
fn check_illumination(scene: &Scene, w: usize, h: usize) {
    let truth = similarity(w, h);
    let mut a = scene.render(w, h, |u, v| (u, v));
    let mut b = scene.render(w, h, |u, v| invert(&truth, u, v));
    add_noise(&mut a, 2.0, 9);
    add_noise(&mut b, 2.0, 10);
    b.as_mut_slice().iter_mut().for_each(|p| *p += 20.0);
    let (i1, i2) = (a.to_u8(), b.to_u8());
    let with = estimate(Affine, true, &i1, &i2).unwrap_or_else(|e| panic!("{}: {e}", scene.name()));
    let err = epe(with.model(), |u, v| truth.displacement(u, v), w, h);
    let without = estimate(Affine, false, &i1, &i2)
        .map(|r| format!("{:.3} px", epe(r.model(), |u, v| truth.displacement(u, v), w, h)))
        .unwrap_or_else(|e| format!("{e}"));
    let mean = a.as_slice().iter().map(|&p| f64::from(p)).sum::<f64>() / (w * h) as f64;
    println!(
        "illumination {:<22} {w}x{h} (mean gray {mean:.0}): EPE {err:.5} px (bound 0.02), ζ = {:.2}; without ζ: {without}",
        scene.name(),
        with.illumination()
    );
    assert!(err <= 0.02, "{}: EPE {err}", scene.name());
    assert!((with.illumination() + 20.0).abs() < 1.5, "ζ = {}", with.illumination());
}

#[test]
fn illumination_offset() {
    check_illumination(&procedural(41), 256, 256);
    for scene in photos() {
        check_illumination(&scene, 256, 256);
    }
}

/// Translations up to 48 px converge (to < 0.05 px EPE) with the default levels.
fn check_capture(scene: &Scene, w: usize, h: usize) {
    for (tx, ty) in [(48.0, 0.0), (0.0, -48.0), (-34.0, 34.0)] {
        let truth = translation(w, h, tx, ty);
        let (i1, i2) = pair(scene, w, h, &truth, 51);
        let r = estimate(Affine, false, &i1, &i2)
            .unwrap_or_else(|e| panic!("{} ({tx}, {ty}): {e}", scene.name()));
        let err = epe(r.model(), |u, v| truth.displacement(u, v), w, h);
        println!("capture {:<22} {w}x{h} t = ({tx}, {ty}): EPE {err:.4} px", scene.name());
        assert!(err < 0.05, "{} t = ({tx}, {ty}): EPE {err}", scene.name());
    }
}

#[test]
fn large_translations_converge_with_default_levels() {
    assert_eq!(MotionConfig::default().levels, vservo::motion::DEFAULT_LEVELS);
    check_capture(&procedural(61), 320, 240);
    for scene in photos() {
        check_capture(&scene, 320, 240);
    }
}

// ---------------------------------------------------------------------------------------
// Failures and options.

fn texture_failure(r: vservo::Result<vservo::motion::MotionEstimate>) -> bool {
    matches!(r, Err(Error::Motion(MotionFailure::TooLittleTexture { .. })))
}

#[test]
fn textureless_images_fail_typed() {
    let flat = GrayImage::filled(128, 96, 128);
    assert!(texture_failure(estimate(Affine, false, &flat, &flat)));
    // Flat plus independent noise σ = 2 in each frame: still no texture to track.
    let mut a = GrayImageF32::filled(128, 96, 128.0);
    let mut b = a.clone();
    add_noise(&mut a, 2.0, 1);
    add_noise(&mut b, 2.0, 2);
    let r = estimate(Affine, true, &a.to_u8(), &b.to_u8());
    assert!(texture_failure(r.clone()), "{r:?}");
    // A ramp: texture along u only (the aperture problem).
    let ramp = GrayImage::from_fn(128, 96, |u, _| (u * 2) as u8);
    let shifted = GrayImage::from_fn(128, 96, |u, _| ((u * 2) as u8).saturating_add(2));
    assert!(texture_failure(estimate(Constant, false, &ramp, &shifted)));
}

#[test]
fn bad_inputs_are_errors() {
    let a = GrayImage::filled(64, 64, 0);
    let b = GrayImage::filled(64, 48, 0);
    let mut est = MotionEstimator::new(MotionConfig::default()).unwrap();
    assert!(matches!(est.estimate(&a, &b, None, None), Err(Error::SizeMismatch { .. })));
    let mask = GrayImage::from_fn(64, 64, |u, v| u8::from(u < 3 && v < 3));
    let t = procedural(3);
    let (i1, i2) = pair(&t, 64, 64, &translation(64, 64, 1.0, 0.0), 3);
    assert!(matches!(
        est.estimate(&i1, &i2, Some(&mask), None),
        Err(Error::Motion(MotionFailure::TooLittleSupport { pixels: 9, needed: 30 }))
    ));
    assert!(matches!(
        est.estimate(&i1, &i2, Some(&GrayImage::filled(3, 3, 1)), None),
        Err(Error::SizeMismatch { .. })
    ));
    assert!(est.estimate_next(&b, None, None).is_err());
    assert!(MotionEstimator::new(MotionConfig { levels: 0, ..MotionConfig::default() }).is_err());
    let nan = MotionModel::new(Affine, [0.0, 0.0], [f64::NAN; 8]);
    assert!(est.estimate(&i1, &i2, None, Some(&nan)).is_err());
}

/// The support mask selects whose motion is estimated; the origin defaults to its centre
/// of gravity.
#[test]
fn mask_selects_the_region() {
    let (w, h) = (256, 192);
    let left = translation(w, h, 1.0, 0.5);
    let right = translation(w, h, -2.0, 1.5);
    let t = procedural(71);
    let a = t.render(w, h, |u, v| (u, v));
    let b = t.render(w, h, |u, v| if u < 128.0 { (u - 1.0, v - 0.5) } else { (u + 2.0, v - 1.5) });
    let mask = GrayImage::from_fn(w, h, |u, _| u8::from(u >= 140));
    let mut est = MotionEstimator::new(MotionConfig::new(Affine)).unwrap();
    let r = est.estimate(&a.to_u8(), &b.to_u8(), Some(&mask), None).unwrap();
    let o = r.model().origin();
    assert!((o[0] - 197.5).abs() < 1e-9 && (o[1] - 95.5).abs() < 1e-9, "{o:?}");
    let (dx, dy) = r.model().displacement(200.0, 100.0);
    assert!((dx + 2.0).abs() < 0.02 && (dy - 1.5).abs() < 0.02, "({dx}, {dy})");
    assert!(est.weights().at(10, 10) == 0.0 && est.weights().at(200, 100) > 0.5);
    let _ = (left, right);
}

/// A sequence: `estimate_next` reuses the previous pyramid and gives the same answer as a
/// fresh estimate; a warm start from the previous motion needs no more passes.
#[test]
fn sequence_with_pyramid_reuse_and_warm_start() {
    let (w, h) = (192, 160);
    let t = procedural(81);
    let step = translation(w, h, 2.0, -1.0);
    let frames: Vec<GrayImage> = (0..3)
        .map(|k| {
            let k = k as f64;
            t.render(w, h, |u, v| (u - 2.0 * k, v + k)).to_u8()
        })
        .collect();
    let mut est = MotionEstimator::new(MotionConfig::new(Affine)).unwrap();
    let first = est.estimate(&frames[0], &frames[1], None, None).unwrap();
    let next = est.estimate_next(&frames[2], None, Some(first.model())).unwrap();
    let fresh = MotionEstimator::new(MotionConfig::new(Affine))
        .unwrap()
        .estimate(&frames[1], &frames[2], None, None)
        .unwrap();
    for r in [&first, &next, &fresh] {
        let err = epe(r.model(), |u, v| step.displacement(u, v), w, h);
        assert!(err < 0.01, "EPE {err}");
    }
    assert!(next.passes() <= fresh.passes(), "warm {} vs cold {}", next.passes(), fresh.passes());
    let wmin = est.weights().as_slice().iter().cloned().fold(f32::MAX, f32::min);
    let wmax = est.weights().as_slice().iter().cloned().fold(f32::MIN, f32::max);
    assert!(wmin >= 0.0 && wmax <= 1.0);
}

/// `estimate_again` (both pyramids kept) and `estimate_against` (image 1's kept) give the
/// estimates, bit for bit, and the weights of fresh estimators on the same images; without
/// a previous pair, or with another size, they fail.
#[test]
fn pyramids_kept_for_another_support_or_another_image_2() {
    let (w, h) = (160, 128);
    let t = procedural(83);
    let frames: Vec<GrayImage> =
        (0..3).map(|k| t.render(w, h, |u, v| (u - 1.5 * k as f64, v + 0.5 * k as f64)).to_u8()).collect();
    let left = GrayImage::from_fn(w, h, |u, _| u8::from(u < 100));
    let mut kept = MotionEstimator::new(MotionConfig::new(Affine)).unwrap();
    assert!(kept.estimate_again(None, None).is_err());
    assert!(kept.estimate_against(&frames[1], None, None).is_err());
    let fresh = |a: &GrayImage, b: &GrayImage, m: Option<&GrayImage>| {
        let mut e = MotionEstimator::new(MotionConfig::new(Affine)).unwrap();
        let r = e.estimate(a, b, m, None).unwrap();
        (r, e.weights().clone())
    };
    kept.estimate(&frames[0], &frames[1], None, None).unwrap();
    let again = kept.estimate_again(Some(&left), None).unwrap();
    let (expected, weights) = fresh(&frames[0], &frames[1], Some(&left));
    assert_eq!(again, expected);
    assert_eq!(kept.weights().as_slice(), weights.as_slice());
    let against = kept.estimate_against(&frames[2], None, None).unwrap();
    let (expected, weights) = fresh(&frames[0], &frames[2], None);
    assert_eq!(against, expected);
    assert_eq!(kept.weights().as_slice(), weights.as_slice());
    let (dx, dy) = against.model().displacement(80.0, 64.0);
    assert!((dx - 3.0).abs() < 0.02 && (dy + 1.0).abs() < 0.02, "({dx}, {dy})");
    assert!(kept.estimate_against(&GrayImage::filled(64, 64, 9), None, None).is_err());
}

/// The adaptive scale copes with a noise level a fixed cut-off of 8 gray levels does not
/// suit: σ = 8 per frame.
#[test]
fn adaptive_scale_under_strong_noise() {
    let (w, h) = (256, 256);
    let truth = similarity(w, h);
    let t = procedural(91);
    let mut a = t.render(w, h, |u, v| (u, v));
    let mut b = t.render(w, h, |u, v| invert(&truth, u, v));
    add_noise(&mut a, 8.0, 1);
    add_noise(&mut b, 8.0, 2);
    let r = estimate(Affine, false, &a.to_u8(), &b.to_u8()).unwrap();
    let err = epe(r.model(), |u, v| truth.displacement(u, v), w, h);
    println!(
        "noise σ = 8: EPE {err:.4} px, final cut-off {:.1} gray levels, support {:.3}",
        r.scale(),
        r.support_share()
    );
    assert!(err < 0.03 && r.scale() > 8.0 && r.support_share() > 0.9, "EPE {err}, scale {}", r.scale());
}

/// Guard against slow convergence coming back unnoticed (issue 22): the passes per level
/// on a fixed generated pair (`similarity_pair(256, 256)`, the `motion/affine/256x256`
/// bench's: deterministic), where wall-clock time is not. Measured (AMD EPYC, AVX2):
/// [1, 2, 3, 1, 2] passes, level 0 (full resolution) first, 9 in all, with the correction
/// and without, with the cut-offs widened (`MotionConfig::cutoff_widening`, as the bench
/// runs) and without, unchanged by the noise-based stopping rule and by the Aitken extrapolation,
/// on or off (issue 22: the pair converges fast, no two increments in a ratio to
/// extrapolate; the noise resolves less than the tolerances); a change of the estimator
/// that needs more passes fails here and must say why.
#[test]
fn passes_per_level_on_the_bench_pair() {
    let (i1, i2) = vservo::motion::synthetic::similarity_pair(256, 256, true);
    for (correction, widening) in [(true, false), (false, false), (true, true), (false, true)] {
        let mut config = MotionConfig::new(Affine);
        config.interpolation_bias_correction = correction;
        config.cutoff_widening = widening;
        let r = MotionEstimator::new(config).unwrap().estimate(&i1, &i2, None, None).unwrap();
        let per_level: Vec<usize> = (0..r.levels()).map(|l| r.passes_at_level(l)).collect();
        println!(
            "correction {correction}, widening {widening}: passes per level {per_level:?}, total {}",
            r.passes()
        );
        assert_eq!(per_level.iter().sum::<usize>(), r.passes());
        assert_eq!(r.levels(), 5);
        assert!(r.converged());
        let bound = [1, 2, 3, 1, 2];
        for (level, (&got, &most)) in per_level.iter().zip(&bound).enumerate() {
            assert!(got <= most, "level {level}: {got} passes, at most {most} expected ({per_level:?})");
        }
        assert!(r.passes() <= 9, "{} passes in all, at most 9 ({per_level:?})", r.passes());
    }
}

/// The same guard on the photo pairs of `vservo bench` and the criterion benches
/// (`synthetic::photo_pair`: each photo of `../shared/data` under the known affine motion,
/// 256x256 and 640x480; skipped without the folder): the passes per level, level 0 first,
/// measured (AMD EPYC, AVX2) with the default options (no Aitken extrapolation: it is off by
/// default, `MotionConfig::extrapolation`) and with the cut-offs widened, are asserted as
/// upper bounds. With the
/// extrapolation on, the coarser levels took fewer (brick 640x480: 1 3 6 1 2 against
/// 1 4 10 1 2); the noise-based stopping rule changes none of these counts (the noise
/// resolves 0.001–0.02 px at the corners, below every level's tolerance).
#[test]
fn passes_per_level_on_the_photo_pairs() {
    let Some(dir) = data_dir() else {
        println!("note: ../shared/data not found, photo pass counts skipped");
        return;
    };
    // Every pair is run before the bounds are checked, so a failure lists all the counts.
    let mut over = Vec::new();
    for (name, size, bound, bound_widening) in PHOTO_PASSES {
        let Ok(img) = image::open(dir.join(name)) else {
            println!("note: {name} not found, skipped");
            continue;
        };
        let luma = img.to_luma8();
        let photo =
            GrayImage::from_vec(luma.width() as usize, luma.height() as usize, luma.into_raw()).unwrap();
        let (w, h) = size;
        let (i1, i2) = vservo::motion::synthetic::photo_pair(&photo, w, h);
        for (widening, bound) in [(false, bound), (true, bound_widening)] {
            let config = MotionConfig { cutoff_widening: widening, ..MotionConfig::new(Affine) };
            let r = MotionEstimator::new(config).unwrap().estimate(&i1, &i2, None, None).unwrap();
            let per_level: Vec<usize> = (0..r.levels()).map(|l| r.passes_at_level(l)).collect();
            let truth = vservo::motion::synthetic::photo_motion(w, h);
            let err = epe(r.model(), |u, v| truth.displacement(u, v), w, h);
            println!("photo passes {name} {w}x{h} widening {widening}: {per_level:?}, EPE {err:.5} px");
            assert!(r.converged() && err < 0.01, "{name} {w}x{h} widening {widening}: EPE {err}");
            for (level, (&got, &most)) in per_level.iter().zip(&bound).enumerate() {
                if got > most {
                    over.push(format!(
                        "{name} {w}x{h} widening {widening} level {level}: {got} passes, at most {most} ({per_level:?})"
                    ));
                }
            }
        }
    }
    assert!(over.is_empty(), "{over:#?}");
}

/// Passes per level, level 0 first.
type PerLevel = [usize; 5];

/// Passes per level measured on the photo pairs (level 0 first), asserted as bounds: with
/// the default options, and with the cut-offs widened (`MotionConfig::cutoff_widening`, as
/// `vservo motion` and the bench run; issue 22 round 4: level 2 from up to 10 passes to at
/// most 5, level 1 from up to 6 to at most 3).
const PHOTO_PASSES: [(&str, (usize, usize), PerLevel, PerLevel); 10] = [
    ("astronaut.png", (256, 256), [2, 2, 5, 1, 2], [2, 2, 4, 1, 2]),
    ("astronaut.png", (640, 480), [1, 4, 5, 1, 2], [1, 2, 4, 1, 2]),
    ("brick.png", (256, 256), [1, 5, 4, 1, 3], [1, 2, 3, 1, 3]),
    ("brick.png", (640, 480), [1, 4, 10, 1, 2], [1, 2, 4, 1, 2]),
    ("coffee.png", (256, 256), [2, 6, 6, 1, 2], [2, 3, 4, 1, 2]),
    ("coffee.png", (640, 480), [2, 3, 5, 1, 2], [2, 2, 4, 1, 2]),
    ("grass.png", (256, 256), [2, 2, 4, 1, 2], [2, 2, 4, 1, 2]),
    ("grass.png", (640, 480), [1, 2, 4, 1, 2], [1, 2, 4, 1, 2]),
    ("hubble_deep_field.jpg", (256, 256), [2, 5, 6, 1, 2], [1, 3, 4, 1, 2]),
    ("hubble_deep_field.jpg", (640, 480), [1, 6, 9, 1, 2], [1, 2, 5, 1, 2]),
];
