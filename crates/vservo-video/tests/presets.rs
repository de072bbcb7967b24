//! The scene presets' truth is what each preset promises: the walker stands still when it
//! should with its limbs at rest, the other walker crosses in front, the post hides the
//! target when it passes behind it, `in_sight` toggles as the target enters, leaves and comes
//! back. Small images and short runs (the events are placed as fractions of the run).

use vservo::image::GrayImage;
use vservo_video::synthetic::{shared_data_dir, Photos, SceneVideo, TruthRow, IN_SIGHT_SHARE};

fn render(name: &str, frames: usize) -> (SceneVideo, Vec<GrayImage>, Vec<TruthRow>) {
    let mut video = SceneVideo::preset(name, 320, 240, Some(frames), 7, &Photos::default()).unwrap();
    video.noise_sigma = 0.0;
    let (images, truth) = video.render().unwrap();
    assert_eq!((images.len(), truth.len()), (frames, frames));
    (video, images, truth)
}

/// Checks every preset's rows share: visible_share within the image share, `in_sight` its
/// threshold, the outline a rectangle about the centre.
fn consistent(name: &str, truth: &[TruthRow]) {
    for r in truth {
        let s = r.scene.as_ref().unwrap();
        assert!(
            r.visible_share <= s.in_image_share + 0.01,
            "{name} {}: {} {}",
            r.frame,
            r.visible_share,
            s.in_image_share
        );
        assert_eq!(r.in_sight, r.visible_share >= IN_SIGHT_SHARE);
        let mx = r.corners.iter().map(|c| c.0).sum::<f64>() / 4.0;
        let my = r.corners.iter().map(|c| c.1).sum::<f64>() / 4.0;
        assert!((mx - r.centre.0).abs() < 1e-9 && (my - r.centre.1).abs() < 1e-9);
    }
}

/// Frames from `a` to `b` (fractions of the run), shrunk by `margin` frames at each end.
fn span(frames: usize, a: f64, b: f64, margin: usize) -> std::ops::Range<usize> {
    let n = (frames - 1) as f64;
    (a * n).ceil() as usize + margin..(b * n).floor() as usize + 1 - margin
}

#[test]
fn the_walker_stands_still_with_its_limbs_at_rest() {
    let (video, images, truth) = render("walker", 120);
    consistent("walker", &truth);
    let stand = span(120, 0.35, 0.5, 0);
    for r in &truth {
        let standing = r.scene.as_ref().unwrap().standing;
        assert_eq!(standing, stand.contains(&r.frame) && r.frame > stand.start, "frame {}", r.frame);
        // The limbs are behind the torso: nothing hides it.
        assert!(r.in_sight && r.visible_share > 0.97, "frame {}: {}", r.frame, r.visible_share);
    }
    let still = span(120, 0.35, 0.5, 3);
    assert!(still.len() >= 10);
    for k in still.clone() {
        assert_eq!(truth[k].centre, truth[still.start].centre);
        assert_eq!(video.target_swing_deg(k), 0.0);
        // Without noise, a still walker gives the same picture.
        assert!(images[k] == images[still.start], "frame {k} differs");
    }
    // Walking: the legs swing (up to 25 degrees) while the torso translates.
    let walking: Vec<f64> = (0..35).map(|k| video.target_swing_deg(k).abs()).collect();
    assert!(walking.iter().cloned().fold(0.0, f64::max) > 15.0);
    assert!(images[10] != images[11]);
    assert!(truth[119].centre.0 > truth[0].centre.0 + 150.0);
}

#[test]
fn the_second_walker_crosses_in_front_of_the_target() {
    let (_, _, truth) = render("crossing", 100);
    consistent("crossing", &truth);
    let gap = |r: &TruthRow| r.scene.as_ref().unwrap().distractor.unwrap().centre.0 - r.centre.0;
    // It starts on the right, ends on the left, and passes at the middle frame.
    assert!(gap(&truth[0]) > 100.0 && gap(&truth[99]) < -100.0);
    let cross = truth.iter().position(|r| gap(r) < 0.0).unwrap();
    assert!((48..=52).contains(&cross), "{cross}");
    // In front: it hides the target around the crossing, not far from it.
    assert!(!truth[cross].in_sight && truth[cross].occluded, "{}", truth[cross].visible_share);
    let hidden: Vec<usize> = truth.iter().filter(|r| !r.in_sight).map(|r| r.frame).collect();
    assert!(hidden.iter().all(|k| k.abs_diff(cross) < 12), "{hidden:?}");
    assert!(truth.iter().filter(|r| gap(r).abs() > 80.0).all(|r| r.visible_share > 0.97));
}

#[test]
fn the_post_hides_the_target_where_it_passes_and_the_target_leaves_the_image() {
    let (video, _, truth) = render("post", 120);
    consistent("post", &truth);
    let post = video.post.as_ref().unwrap();
    let f = video.focal_px();
    let post_x = post.x * 320.0;
    let reach = 0.5 * post.width * f / post.depth + 0.5 * video.target.torso_size.0 * f / video.target.depth;
    for r in &truth {
        let s = r.scene.as_ref().unwrap();
        let behind = (r.centre.0 - post_x).abs() < reach - 2.0;
        let clear = (r.centre.0 - post_x).abs() > reach + 1.0;
        if behind && s.in_image_share > 0.99 {
            assert!(r.occluded, "frame {}", r.frame);
        }
        if clear && s.in_image_share > 0.99 {
            assert!(!r.occluded && r.visible_share > 0.97, "frame {}: {}", r.frame, r.visible_share);
        }
        // Right behind the post, the target is out of sight.
        if (r.centre.0 - post_x).abs() < 2.0 {
            assert!(!r.in_sight, "frame {}: {}", r.frame, r.visible_share);
        }
    }
    // In sight, behind the post, in sight, out by the right edge, back in, behind the post,
    // in sight again.
    let mut runs: Vec<bool> = truth.iter().map(|r| r.in_sight).collect();
    runs.dedup();
    assert_eq!(runs, [true, false, true, false, true, false, true]);
    // Out of the image from 40 % to 52 % of the run: beyond the eptz view's reach.
    for k in span(120, 0.40, 0.52, 0) {
        assert_eq!(truth[k].scene.as_ref().unwrap().in_image_share, 0.0, "frame {k}");
        assert_eq!(truth[k].visible_px, 0);
    }
    assert!(video.describe().iter().any(|l| l.contains("pan limit")));
}

#[test]
fn in_sight_toggles_as_the_target_enters_leaves_and_comes_back() {
    let (_, _, truth) = render("enter", 120);
    consistent("enter", &truth);
    let sight: Vec<bool> = truth.iter().map(|r| r.in_sight).collect();
    let toggles = sight.windows(2).filter(|w| w[0] != w[1]).count();
    assert_eq!(toggles, 3, "{sight:?}");
    assert!(!sight[0] && sight[45] && !sight[95] && sight[119]);
    assert_eq!(truth[0].visible_px, 0);
    // No occluder: what is seen is what is inside the image, and it comes in gradually.
    for r in &truth {
        let s = r.scene.as_ref().unwrap();
        assert!((r.visible_share - s.in_image_share).abs() < 0.03, "frame {}", r.frame);
    }
    assert!(truth.iter().any(|r| (0.2..0.8).contains(&r.visible_share)));
}

#[test]
fn presets_are_deterministic_and_unknown_ones_refused() {
    let a = SceneVideo::preset("crossing", 96, 72, Some(4), 3, &Photos::default()).unwrap().render().unwrap();
    let b = SceneVideo::preset("crossing", 96, 72, Some(4), 3, &Photos::default()).unwrap().render().unwrap();
    assert_eq!(a, b);
    let err = SceneVideo::preset("dance", 96, 72, None, 3, &Photos::default()).unwrap_err();
    assert!(err.to_string().contains("dance"));
    assert_eq!(SceneVideo::preset("walker", 96, 72, None, 3, &Photos::default()).unwrap().frames, 360);
}

/// With the shared photographs (skipped without them): they are on the torso, the other
/// walker, the post and the background, and said so in the description.
#[test]
fn the_photographs_are_used_where_present() {
    let Some(dir) = shared_data_dir() else {
        eprintln!("skipped: no shared/data folder");
        return;
    };
    let photos = Photos::from_dir(&dir).unwrap();
    let video = SceneVideo::preset("post", 160, 120, Some(3), 1, &photos).unwrap();
    let lines = video.describe().join("\n");
    for (part, name) in [(&photos.background, "grass"), (&photos.torso, "astronaut"), (&photos.post, "brick")]
    {
        if part.is_some() {
            assert!(lines.contains(name), "{name}: {lines}");
        }
    }
    let (_, truth) = video.render().unwrap();
    assert!(truth[0].in_sight);
}
