//! Leaving out of the fit the support's pixels that follow the background's motion rather
//! than the object's (see [`OcclusionRejection`]).

use crate::detection::SupportMask;
use crate::image::GrayImage;
use crate::motion::MotionModel;

use super::config::OcclusionRejection;
use super::state::{LeftOut, Track};
use super::support::EvidenceField;

/// The support's pixels (indices in the image) that follow the background's motion
/// `background` better than the object's `model` by the rejection's margin (see
/// [`OcclusionRejection`]), and the count of those that follow the object's better by it.
pub(super) fn background_pixels(
    track: &Track,
    previous: &GrayImage,
    image: &GrayImage,
    model: &MotionModel,
    background: &impl Fn(f64, f64) -> (f64, f64),
    rejection: &OcclusionRejection,
) -> (Vec<usize>, usize) {
    // The support is in the previous frame (image 1 of the estimate): compare it with the
    // current frame displaced by either motion.
    let (mut out, mut own) = (Vec::new(), 0);
    let Some(field) =
        EvidenceField::new(&track.support, track.support_bbox, 0, previous, image, model, background, false)
    else {
        return (out, own);
    };
    let w = track.support.width();
    field.for_each(|u, v, e| {
        if !track.support.at(u, v) {
            return;
        }
        if e < -rejection.threshold {
            out.push(v * w + u);
        } else if e > rejection.threshold {
            own += 1;
        }
    });
    (out, own)
}

/// The support (mask and gray mask) without `pixels` (indices in the image of the previous
/// frame), where they were and moved by `shift` (the background's, rounded), widened by one
/// pixel around: an occluder moves on with the background, background at the support's rim
/// stays where it was relative to the support.
pub(super) fn support_without(track: &Track, groups: &[&LeftOut]) -> (SupportMask, GrayImage) {
    let (mut mask, mut gray) = (track.support.clone(), track.support_gray.clone());
    for group in groups {
        clear_around(&mut mask, &mut gray, &group.pixels, group.shift);
    }
    (mask, gray)
}

/// Clears `pixels` of the mask and gray mask, where they were and moved by `shift`, one pixel
/// around.
fn clear_around(mask: &mut SupportMask, gray: &mut GrayImage, pixels: &[usize], shift: (i64, i64)) {
    let (w, h) = (mask.width() as i64, mask.height() as i64);
    let shifts: &[(i64, i64)] = if shift == (0, 0) { &[(0, 0)] } else { &[(0, 0), shift] };
    for &i in pixels {
        for &(su, sv) in shifts {
            let (u, v) = ((i as i64 % w) + su, (i as i64 / w) + sv);
            for b in (v - 1).max(0)..=(v + 1).min(h - 1) {
                for a in (u - 1).max(0)..=(u + 1).min(w - 1) {
                    let j = (b * w + a) as usize;
                    mask.as_mut_slice()[j] = false;
                    gray.as_mut_slice()[j] = 0;
                }
            }
        }
    }
}
