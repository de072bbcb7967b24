//! The renderer's four checks (issue 5): exact geometry, image motion of a moving plane and
//! the plane-induced homography, no aliasing shimmer when minified, and typed errors.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vservo::camera::{project, CameraIntrinsics, PixelPoint};
use vservo::image::{GrayImage, GrayImageF32};
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture, TextureFilter};
use vservo::Error;

/// A `n × n`-square checkerboard texture of `size × size` texels (white square at (0, 0)).
fn checkerboard(size: usize, squares: usize) -> Arc<Texture> {
    let side = size / squares;
    let img =
        GrayImage::from_fn(size, size, |u, v| if (u / side + v / side).is_multiple_of(2) { 255 } else { 0 });
    Arc::new(Texture::from_image(&img).unwrap())
}

/// Pose of a patch at `centre`, tilted by `tilt` about an in-plane axis at angle `axis`
/// from `x`, then turned by `spin` about its own normal.
fn tilted(centre: Vector3<f64>, tilt: f64, axis: f64, spin: f64) -> Isometry3<f64> {
    let axis = Vector3::new(axis.cos(), axis.sin(), 0.0);
    let r =
        UnitQuaternion::from_scaled_axis(axis * tilt) * UnitQuaternion::from_scaled_axis(Vector3::z() * spin);
    Isometry3::from_parts(Translation3::from(centre), r)
}

fn gaussian_blur(img: &GrayImage, sigma: f64) -> GrayImageF32 {
    let (w, h) = img.dimensions();
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-r..=r).map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp() as f32).collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|x| x / sum).collect();
    let src = img.to_f32();
    let clampi = |x: isize, n: usize| x.clamp(0, n as isize - 1) as usize;
    let tmp = GrayImageF32::from_fn(w, h, |u, v| {
        (-r..=r).map(|i| k[(i + r) as usize] * src.at(clampi(u as isize + i, w), v)).sum()
    });
    GrayImageF32::from_fn(w, h, |u, v| {
        (-r..=r).map(|i| k[(i + r) as usize] * tmp.at(u, clampi(v as isize + i, h))).sum()
    })
}

/// Sub-pixel X-junction: the point `p` that makes every gradient `g_q` of the window
/// orthogonal to `q - p` (least squares), iterated from `start`.
fn refine_junction(img: &GrayImageF32, start: PixelPoint, radius: i64) -> Option<PixelPoint> {
    let mut p = Vector2::new(start.u, start.v);
    for _ in 0..10 {
        let (cu, cv) = (p.x.round() as i64, p.y.round() as i64);
        let mut a = Matrix2::zeros();
        let mut b = Vector2::zeros();
        for v in cv - radius..=cv + radius {
            for u in cu - radius..=cu + radius {
                if u < 1 || v < 1 || u + 1 >= img.width() as i64 || v + 1 >= img.height() as i64 {
                    return None;
                }
                let (uu, vv) = (u as usize, v as usize);
                let gx = 0.5 * f64::from(img.at(uu + 1, vv) - img.at(uu - 1, vv));
                let gy = 0.5 * f64::from(img.at(uu, vv + 1) - img.at(uu, vv - 1));
                let g = Vector2::new(gx, gy);
                let ggt = g * g.transpose();
                a += ggt;
                b += ggt * Vector2::new(u as f64, v as f64);
            }
        }
        let next = a.try_inverse()? * b;
        let moved = (next - p).norm();
        p = next;
        if moved < 1e-4 {
            break;
        }
    }
    Some(PixelPoint::new(p.x, p.y))
}

/// (1) Geometry is exact: the checkerboard corners of a patch, found in the image, are the
/// pinhole projections of the patch points they mark, within 0.1 px, for tilts up to 60°.
///
/// Two patches: a rectangle with a 4×4 checkerboard (its 9 inner corners are the corners of
/// its 16 squares), and an infinite plane whose tile (the patch copy) is a 2×2 checkerboard,
/// so its junctions are the tiles' corners and centres.
#[test]
fn checkerboard_corners_project_within_a_tenth_of_a_pixel() {
    let cam = CameraIntrinsics::new(420.0, 410.0, 161.3, 118.7, 320, 240).unwrap();
    let mut renderer =
        Renderer::new(cam, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst: f64 = 0.0;
    let mut count = 0;
    for &tilt_deg in &[0.0, 20.0, 40.0, 60.0] {
        for case in 0..2 {
            let mut worst_here: f64 = 0.0;
            let tilt = f64::to_radians(tilt_deg);
            let axis = rng.gen_range(0.0..std::f64::consts::PI);
            let spin = rng.gen_range(-0.5..0.5);
            let centre = Vector3::new(rng.gen_range(-0.03..0.03), rng.gen_range(-0.03..0.03), 1.0);
            let w_m_p = tilted(centre, tilt, axis, spin);
            let (scene, marks) = if case == 0 {
                let side = 0.4;
                let mut scene = Scene::new();
                scene.push(Patch::rectangle(checkerboard(256, 4), side, side, w_m_p).unwrap());
                let marks: Vec<(f64, f64)> = (-1..=1)
                    .flat_map(|i| (-1..=1).map(move |j| (i as f64 * side / 4.0, j as f64 * side / 4.0)))
                    .collect();
                (scene, marks)
            } else {
                let tile = 0.24;
                let mut scene = Scene::new();
                scene.push(Patch::infinite_plane(checkerboard(256, 2), tile, tile, w_m_p).unwrap());
                let marks: Vec<(f64, f64)> = (-4..=4)
                    .flat_map(|i| (-4..=4).map(move |j| (i as f64 * tile / 2.0, j as f64 * tile / 2.0)))
                    .collect();
                (scene, marks)
            };
            renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
            let blurred = gaussian_blur(renderer.image(), 1.5);
            for (x, y) in marks {
                let (p, depth) = project(&w_m_p, &Point3::new(x, y, 0.0)).unwrap();
                let expected = cam.to_pixel(p);
                // Junctions far on the tilted plane get small; keep the ones with room.
                let margin = 12.0;
                if depth > 1.25
                    || expected.u < margin
                    || expected.v < margin
                    || expected.u > 320.0 - margin
                    || expected.v > 240.0 - margin
                {
                    continue;
                }
                // Start from a point 1-2 px off so the answer comes from the image.
                let start = PixelPoint::new(expected.u + 1.3, expected.v - 0.8);
                let found = refine_junction(&blurred, start, 7).expect("junction found");
                let err = ((found.u - expected.u).powi(2) + (found.v - expected.v).powi(2)).sqrt();
                assert!(
                    err < 0.1,
                    "tilt {tilt_deg}°, case {case}: junction ({x}, {y}) at ({:.3}, {:.3}), projected ({:.3}, {:.3}), error {err:.3} px",
                    found.u,
                    found.v,
                    expected.u,
                    expected.v
                );
                worst_here = worst_here.max(err);
                count += 1;
            }
            println!("tilt {tilt_deg}°, case {case}: worst {worst_here:.4} px");
            worst = worst.max(worst_here);
        }
    }
    assert!(count >= 40, "only {count} junctions checked");
    println!("{count} junctions, worst error {worst:.4} px");
}

/// Translation of `b` relative to `a` (`b(u) = a(u - d)`), by Lucas-Kanade iterations on the
/// window `[m, w - m) × [m, h - m)`, `a` bilinearly resampled.
fn lucas_kanade_shift(a: &GrayImage, b: &GrayImage, m: usize) -> Vector2<f64> {
    let a = a.to_f32();
    let b = b.to_f32();
    let (w, h) = a.dimensions();
    let sample = |img: &GrayImageF32, x: f64, y: f64| {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (i, j) = (x0 as usize, y0 as usize);
        let p = |u: usize, v: usize| f64::from(img.at(u, v));
        (1.0 - fy) * ((1.0 - fx) * p(i, j) + fx * p(i + 1, j))
            + fy * ((1.0 - fx) * p(i, j + 1) + fx * p(i + 1, j + 1))
    };
    let mut d = Vector2::zeros();
    for _ in 0..20 {
        let mut hm = Matrix2::zeros();
        let mut g = Vector2::zeros();
        for v in m..h - m {
            for u in m..w - m {
                let (x, y) = (u as f64 - d.x, v as f64 - d.y);
                let ia = sample(&a, x, y);
                let gx = 0.5 * (sample(&a, x + 1.0, y) - sample(&a, x - 1.0, y));
                let gy = 0.5 * (sample(&a, x, y + 1.0) - sample(&a, x, y - 1.0));
                // r(d) = a(u - d) - b(u); dr/dd = -grad a.
                let r = ia - f64::from(b.at(u, v));
                let j = Vector2::new(-gx, -gy);
                hm += j * j.transpose();
                g += j * r;
            }
        }
        let step = -hm.try_inverse().unwrap() * g;
        d += step;
        if step.norm() < 1e-6 {
            break;
        }
    }
    d
}

/// (2a) A fronto-parallel plane translated by `(dx, dy)` at depth `Z` moves the image by
/// `(px dx / Z, py dy / Z)`, to within 0.02 px.
#[test]
fn translated_fronto_parallel_plane_shifts_the_image_by_the_projected_amount() {
    let cam = CameraIntrinsics::centred(400.0, 160, 120).unwrap();
    let texture = Arc::new(Texture::noise(5, 256, 2.0, 40.0).unwrap());
    let z = 1.2;
    let mut scene = Scene::new();
    scene.push(Patch::infinite_plane(texture, 1.0, 1.0, Isometry3::translation(0.013, -0.02, z)).unwrap());
    let mut renderer = Renderer::new(cam, RenderSettings::default()).unwrap();
    renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    let before = renderer.image().clone();
    for &(dx, dy) in &[(0.0041, -0.0023), (-0.0017, 0.0052), (0.0003, 0.0)] {
        scene.set_pose(0, Isometry3::translation(0.013 + dx, -0.02 + dy, z)).unwrap();
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        let shift = lucas_kanade_shift(&before, renderer.image(), 8);
        let expected = Vector2::new(cam.px() * dx / z, cam.py() * dy / z);
        let err = (shift - expected).norm();
        println!("shift {shift:?}, expected {expected:?}, error {err:.4} px");
        assert!(err < 0.02, "shift {shift:?}, expected {expected:?}");
    }
}

/// (2b) A tilted rectangle, magnified, is the texture seen through the plane-induced
/// homography: every pixel equals the bilinear sample of the texture at the point where
/// the pixel's ray meets the plane (computed here by ray/plane intersection), to 1 gray level.
#[test]
fn tilted_plane_is_the_texture_through_the_plane_homography() {
    let cam = CameraIntrinsics::new(300.0, 310.0, 80.2, 61.7, 160, 120).unwrap();
    let source = Texture::noise(9, 32, 1.5, 50.0).unwrap();
    let tex_img = source.level(0).unwrap().to_u8();
    let texture = Arc::new(Texture::from_image(&tex_img).unwrap());
    let (side_w, side_h) = (0.36, 0.30);
    let settings = RenderSettings { labels: true, background: 7.0, ..RenderSettings::default() };
    let mut renderer = Renderer::new(cam, settings).unwrap();
    let w_m_c = Isometry3::translation(0.02, -0.01, -0.1);
    let mut checked = 0;
    for &(tilt, axis) in &[(0.9, 0.3), (-0.7, 1.9)] {
        let w_m_p = tilted(Vector3::new(0.0, 0.0, 0.9), tilt, axis, 0.2);
        let mut scene = Scene::new();
        scene.push(Patch::rectangle(texture.clone(), side_w, side_h, w_m_p).unwrap());
        renderer.render(&scene, &w_m_c, 0.0).unwrap();
        let c_m_p = w_m_c.inverse() * w_m_p;
        let normal = c_m_p.rotation * Vector3::z();
        let origin = c_m_p.translation.vector;
        let labels = renderer.labels().unwrap();
        for v in 0..120 {
            for u in 0..160 {
                let n = cam.to_normalized(PixelPoint::new(u as f64, v as f64));
                let ray = Vector3::new(n.x, n.y, 1.0);
                let lambda = normal.dot(&origin) / normal.dot(&ray);
                let x_p = c_m_p.inverse() * Point3::from(ray * lambda);
                let s = x_p.x * 32.0 / side_w + 15.5;
                let t = x_p.y * 32.0 / side_h + 15.5;
                let inside = (-0.5..=31.5).contains(&s) && (-0.5..=31.5).contains(&t);
                let rendered = renderer.image().at(u, v);
                if !inside {
                    assert_eq!(labels.at(u, v), 0);
                    assert_eq!(rendered, 7);
                    continue;
                }
                assert_eq!(labels.at(u, v), 1);
                // Own bilinear sample of the 8-bit texture (clamped to the edge texels).
                let (s, t) = (s.clamp(0.0, 31.0), t.clamp(0.0, 31.0));
                let (i, j) = ((s.floor() as usize).min(30), (t.floor() as usize).min(30));
                let (a, b) = (s - i as f64, t - j as f64);
                let p = |x: usize, y: usize| f64::from(tex_img.at(x, y));
                let expected = (1.0 - b) * ((1.0 - a) * p(i, j) + a * p(i + 1, j))
                    + b * ((1.0 - a) * p(i, j + 1) + a * p(i + 1, j + 1));
                assert!(
                    (f64::from(rendered) - expected).abs() <= 1.0,
                    "pixel ({u}, {v}): rendered {rendered}, expected {expected:.2}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 3000, "only {checked} pixels on the patch");
}

/// Mean gray level of the central `half`-radius window.
fn mean_gray(img: &GrayImage) -> f64 {
    img.as_slice().iter().map(|&p| f64::from(p)).sum::<f64>() / img.as_slice().len() as f64
}

/// (3) No aliasing shimmer: the mean gray level of a minified high-frequency texture
/// (one-texel black and white stripes, and random black/white texels) stays within 2 levels of the
/// texture's mean as the camera recedes from 0.5 to 100 texels a pixel, fronto-parallel and
/// tilted by 40°. Bilinear sampling without mipmaps fails the same sweep on the stripes
/// (checked, so the test can fail).
#[test]
fn minified_texture_keeps_its_mean_as_the_camera_recedes() {
    let cam = CameraIntrinsics::centred(200.0, 128, 128).unwrap();
    let stripes = Arc::new(
        Texture::from_image(&GrayImage::from_fn(64, 64, |u, _| if u % 2 == 0 { 255 } else { 0 })).unwrap(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // Random, but balanced in every 2×2 block (two white texels, two black), so that any
    // view of more than a few texels has the texture's mean: the check is about filtering,
    // not about which part of a random texture the camera sees.
    let arrangements: [[u8; 4]; 6] =
        [[1, 1, 0, 0], [1, 0, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0], [0, 1, 0, 1], [0, 0, 1, 1]];
    let blocks: Vec<usize> = (0..32 * 32).map(|_| rng.gen_range(0..6)).collect();
    let random = Arc::new(
        Texture::from_image(&GrayImage::from_fn(64, 64, |u, v| {
            255 * arrangements[blocks[(v / 2) * 32 + u / 2]][(v % 2) * 2 + u % 2]
        }))
        .unwrap(),
    );
    let mut trilinear = Renderer::new(cam, RenderSettings::default()).unwrap();
    let mut bilinear =
        Renderer::new(cam, RenderSettings { filter: TextureFilter::Bilinear, ..RenderSettings::default() })
            .unwrap();
    for (name, texture) in [("stripes", stripes), ("random", random)] {
        let texture_mean = texture.mean();
        for &tilt in &[0.0, 40f64.to_radians()] {
            let mut worst: f64 = 0.0;
            let mut worst_bilinear: f64 = 0.0;
            // 64 texels over 0.064 m: at depth Z, 5 Z texels a pixel (fronto-parallel).
            // A geometric sweep, plus the depths of 2, 4 and 6 texels a pixel, where point
            // sampling of the stripes aliases to a constant.
            let mut depths: Vec<f64> = (0..80).map(|k| 0.1 * 1.07f64.powi(k)).collect();
            depths.extend([0.4, 0.8, 1.2]);
            for z in depths {
                let mut scene = Scene::new();
                let w_m_p = tilted(Vector3::new(0.0013, 0.0007, z), tilt, 0.4, 0.0);
                scene.push(Patch::infinite_plane(texture.clone(), 0.064, 0.064, w_m_p).unwrap());
                trilinear.render(&scene, &Isometry3::identity(), 0.0).unwrap();
                bilinear.render(&scene, &Isometry3::identity(), 0.0).unwrap();
                let dev = (mean_gray(trilinear.image()) - texture_mean).abs();
                assert!(dev <= 2.0, "{name}, tilt {tilt:.2}, Z = {z:.3}: mean off by {dev:.2} levels");
                worst = worst.max(dev);
                worst_bilinear = worst_bilinear.max((mean_gray(bilinear.image()) - texture_mean).abs());
            }
            println!(
                "{name}, tilt {tilt:.2}: worst mean error {worst:.3} (bilinear only: {worst_bilinear:.2})"
            );
            if name == "stripes" && tilt == 0.0 {
                assert!(
                    worst_bilinear > 5.0,
                    "the sweep should catch aliasing: bilinear worst {worst_bilinear}"
                );
            }
        }
    }
}

/// (4) Typed errors and the documented background result.
#[test]
fn bad_inputs_are_typed_errors_and_an_empty_view_is_background() {
    let cam = CameraIntrinsics::centred(200.0, 64, 48).unwrap();
    let tex = Arc::new(Texture::noise(1, 32, 2.0, 40.0).unwrap());
    // Empty texture, bad sizes.
    assert!(matches!(Texture::from_image(&GrayImage::new(0, 5)), Err(Error::SizeMismatch { .. })));
    assert!(matches!(
        Patch::rectangle(tex.clone(), -1.0, 1.0, Isometry3::identity()),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(Patch::rectangle(tex.clone(), 1.0, f64::NAN, Isometry3::identity()).is_err());
    // NaN poses.
    let nan_pose = Isometry3::translation(f64::NAN, 0.0, 1.0);
    assert!(matches!(Patch::rectangle(tex.clone(), 1.0, 1.0, nan_pose), Err(Error::InvalidParameter { .. })));
    let mut scene = Scene::new();
    scene.push(Patch::rectangle(tex.clone(), 0.5, 0.5, Isometry3::translation(0.0, 0.0, 1.0)).unwrap());
    assert!(scene.set_pose(0, nan_pose).is_err());
    assert!(scene.set_pose(3, Isometry3::identity()).is_err());
    let settings =
        RenderSettings { background: 40.0, depth: true, labels: true, ..RenderSettings::default() };
    let mut renderer = Renderer::new(cam, settings).unwrap();
    assert!(matches!(renderer.render(&scene, &nan_pose, 0.0), Err(Error::InvalidParameter { .. })));
    assert!(renderer.render(&scene, &Isometry3::identity(), f64::NAN).is_err());
    // Wrong render target size.
    let mut wrong = GrayImage::new(64, 47);
    assert!(matches!(
        renderer.render_into(&scene, &Isometry3::identity(), 0.0, &mut wrong),
        Err(Error::SizeMismatch { .. })
    ));
    // Bad settings.
    assert!(Renderer::new(cam, RenderSettings { background: 300.0, ..settings }).is_err());
    assert!(Renderer::new(cam, RenderSettings { noise_sigma: -1.0, ..settings }).is_err());
    // The patch sees the camera: rendered. Camera turned away (behind everything): background.
    let info = renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    assert_eq!(info.covered_pixels, 64 * 48);
    let turned = Isometry3::rotation(Vector3::y() * std::f64::consts::PI);
    let info = renderer.render(&scene, &turned, 0.0).unwrap();
    assert_eq!(info.covered_pixels, 0);
    assert!(renderer.image().as_slice().iter().all(|&p| p == 40));
    assert!(renderer.depth().unwrap().as_slice().iter().all(|d| d.is_infinite()));
    assert!(renderer.labels().unwrap().as_slice().iter().all(|&l| l == 0));
    // Camera in the patch's plane (edge-on): background too.
    let edge_on = Isometry3::new(Vector3::new(0.0, 0.0, 1.0), Vector3::y() * 0.3);
    assert_eq!(renderer.render(&scene, &edge_on, 0.0).unwrap().covered_pixels, 0);
}

/// Labels and depth: the nearer of two overlapping patches wins, depth is the true `Z`.
#[test]
fn nearest_patch_wins_with_its_true_depth() {
    let cam = CameraIntrinsics::centred(200.0, 64, 64).unwrap();
    let tex = Arc::new(Texture::noise(2, 32, 2.0, 40.0).unwrap());
    let mut scene = Scene::new();
    scene.push(Patch::infinite_plane(tex.clone(), 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let near = tilted(Vector3::new(0.0, 0.0, 1.5), 0.5, 0.0, 0.0);
    scene.push(Patch::rectangle(tex, 0.2, 0.2, near).unwrap());
    let settings = RenderSettings { depth: true, labels: true, ..RenderSettings::default() };
    let mut renderer = Renderer::new(cam, settings).unwrap();
    renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    let (depth, labels) = (renderer.depth().unwrap(), renderer.labels().unwrap());
    assert_eq!(labels.at(32, 32), 2);
    assert_eq!(labels.at(2, 2), 1);
    assert!((depth.at(2, 2) - 3.0).abs() < 1e-5);
    // On the tilted patch, the depth is the ray's intersection with its plane.
    for &(u, v) in &[(32usize, 32usize), (30, 40), (36, 25)] {
        let n = cam.to_normalized(PixelPoint::new(u as f64, v as f64));
        let normal = near.rotation * Vector3::z();
        let ray = Vector3::new(n.x, n.y, 1.0);
        let z = normal.dot(&near.translation.vector) / normal.dot(&ray);
        assert_eq!(labels.at(u, v), 2);
        assert!((f64::from(depth.at(u, v)) - z).abs() < 1e-5, "({u}, {v}): {} vs {z}", depth.at(u, v));
    }
}

/// Sensor noise is seeded, has the requested standard deviation, and motion is the twist.
#[test]
fn noise_is_seeded_gaussian_and_patches_move_by_their_twist() {
    let cam = CameraIntrinsics::centred(200.0, 128, 128).unwrap();
    let settings =
        RenderSettings { background: 100.0, noise_sigma: 3.0, noise_seed: 42, ..RenderSettings::default() };
    let scene = Scene::new();
    let mut a = Renderer::new(cam, settings).unwrap();
    let mut b = Renderer::new(cam, settings).unwrap();
    a.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    b.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    assert_eq!(a.image(), b.image());
    let px = a.image().as_slice();
    let mean = px.iter().map(|&p| f64::from(p)).sum::<f64>() / px.len() as f64;
    let sd = (px.iter().map(|&p| (f64::from(p) - mean).powi(2)).sum::<f64>() / px.len() as f64).sqrt();
    assert!((mean - 100.0).abs() < 0.1 && (sd - 3.0).abs() < 0.1, "mean {mean}, sd {sd}");
    let first = a.image().clone();
    a.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    assert_ne!(a.image(), &first, "the next frame draws new noise");
    a.reseed(42);
    a.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    assert_eq!(a.image(), &first);

    // A patch moving with a twist, rendered at time t, equals the patch placed at pose_at(t).
    let tex = Arc::new(Texture::noise(4, 64, 2.0, 40.0).unwrap());
    let twist = vservo::pose::Twist::new(Vector3::new(0.05, -0.02, 0.1), Vector3::new(0.1, 0.2, -0.3));
    let moving = Patch::rectangle(tex.clone(), 0.4, 0.4, Isometry3::translation(0.0, 0.0, 1.0))
        .unwrap()
        .with_velocity(twist)
        .unwrap();
    let mut scene = Scene::new();
    scene.push(moving.clone());
    let mut r = Renderer::new(cam, RenderSettings::default()).unwrap();
    r.render(&scene, &Isometry3::identity(), 0.7).unwrap();
    let at_t = r.image().clone();
    let mut placed = Scene::new();
    placed.push(Patch::rectangle(tex, 0.4, 0.4, moving.pose_at(0.7)).unwrap());
    r.render(&placed, &Isometry3::identity(), 0.0).unwrap();
    assert_eq!(&at_t, r.image());
    scene.advance(0.7).unwrap();
    r.render(&scene, &Isometry3::identity(), 0.0).unwrap();
    assert_eq!(&at_t, r.image());
}
