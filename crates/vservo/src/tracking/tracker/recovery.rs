//! Loss and re-acquisition: the support scored against the object's appearance, a lost
//! object remembered and searched for again, a confirming track's verdict, the loss itself.

use super::fit::visible_share;
use super::*;

impl Tracker {
    /// Scores the support against the object's template (learning from a frame that
    /// confirms it): `Some` loss when it has not looked like the object for the model's
    /// patience.
    pub(super) fn check_appearance(
        &self,
        track: &mut Track,
        frame: &StepFrame,
        update: &mut TrackUpdate,
    ) -> Option<LossReason> {
        let model = self.config.appearance?;
        let mut template = track.template.take()?;
        let centre = reported_centre(&self.camera, track);
        let integrated = self.camera.to_pixel(track.position.position());
        // The template turns and scales with the composed models whatever the support's
        // transport: a translated template decorrelates from an object that turns or scales
        // (the `turn-scale` preset was lost at its 8th frame), though the motion follows it.
        let to_first = template_map(track, integrated);
        let score = template.observe(
            frame.image,
            &track.support,
            track.support_bbox,
            to_first,
            centre,
            &model,
            visible_share(track),
        );
        update.appearance_score = score;
        if score.is_some_and(|s| s >= model.learn_score) {
            let m = update.object_motion_filtered.or(update.object_motion).unwrap_or_default();
            let velocity = (m.x * self.camera.px(), m.y * self.camera.py());
            track.confirmed = Some(Confirmed { centre, velocity, frame: self.frame });
        }
        let lost = template.below >= model.patience;
        track.template = Some(template);
        lost.then(|| LossReason::AppearanceLost { score: score.unwrap_or(0.0) })
    }

    /// Searches for the lost object: near its predicted centre first, in a window widening
    /// with the frames since it was last confirmed, then around the moving region
    /// differencing finds; takes the track back where the appearance score reaches the
    /// model's. `None` once the object is forgotten (ordinary detection again).
    pub(super) fn reacquire(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        rotation: Vector2<f64>,
    ) -> Result<Option<bool>> {
        let (Some(model), Some(mut lost)) = (self.config.appearance, self.lost_object.take()) else {
            return Ok(None);
        };
        let background = rotation_flow(&self.camera, rotation, dt);
        let shift = background(lost.predicted.u, lost.predicted.v);
        lost.advance(dt, shift, image.dimensions());
        if lost.frames > model.memory_frames {
            return Ok(None);
        }
        let good = |found: Option<(PixelPoint, f64)>| {
            found.filter(|&(c, s)| s >= model.reacquire_score && !self.is_suppressed(c))
        };
        let raw = lost.search(image, lost.predicted, lost.radius(&model));
        let mut found = good(raw);
        if found.is_none() {
            if let Some(region) = self.moving_region(previous, image)? {
                let radius = (region.area() as f64).sqrt() as usize / 2 + 4;
                found = good(lost.search(image, region.centre_of_gravity(), radius));
            }
        }
        let Some((centre, _)) = found else {
            self.lost_object = Some(lost);
            return Ok(Some(false));
        };
        let (w, h) = image.dimensions();
        self.start_track(lost.mask_at(centre, (w, h)), Some(centre), Some(dt))?;
        if self.config.motion_confirmation.is_some() {
            self.retaken = Some(lost.clone());
        }
        if let Some(t) = &mut self.track {
            t.template = Some(Template::from_patch(w, h, &lost.patch, centre, &model));
            t.scales = lost.scales.clone();
            t.confirmed = Some(Confirmed { centre, velocity: lost.velocity, frame: self.frame });
            // The predicted motion is the start: the gate expects the lost object's.
            if let Some(g) = &self.config.motion_gate {
                let (vu, vv) = lost.velocity;
                t.gate_filter = Some(GatePredictor::starting_at(g, (vu * dt, vv * dt))?);
            }
        }
        self.await_confirmation();
        Ok(Some(true))
    }

    /// Keeps the object of a track that ends, to be searched for (with an appearance model,
    /// once its appearance was confirmed); an earlier object is kept if this track never
    /// confirmed its own.
    pub(super) fn remember(&mut self, track: Track) {
        let (Some(_), Some(template), Some(c)) = (self.config.appearance, track.template, track.confirmed)
        else {
            return;
        };
        if template.patch.is_empty() {
            return;
        }
        let frames = self.frame.saturating_sub(c.frame);
        let t = self.period.unwrap_or(0.0) * frames as f64;
        let (w, h) = (self.camera.width() as f64, self.camera.height() as f64);
        let predicted = PixelPoint::new(
            (c.centre.u + c.velocity.0 * t).clamp(0.0, w - 1.0),
            (c.centre.v + c.velocity.1 * t).clamp(0.0, h - 1.0),
        );
        self.lost_object = Some(LostObject {
            patch: template.patch,
            predicted,
            velocity: c.velocity,
            frames,
            scales: track.scales,
        });
    }

    /// A track to be confirmed, after a frame followed: tracking once its centre has moved
    /// far enough from where it was detected, `Some` loss at the window's end if it has not
    /// (see [`MotionConfirmation`]).
    pub(super) fn settle(&mut self, track: &mut Track) -> Option<LossReason> {
        let (Some(rule), Some(c)) = (self.config.motion_confirmation, track.confirmation) else {
            return None;
        };
        let s = self.camera.to_pixel(track.position.position());
        match c.judge(&rule, (s.u - track.s0_px.u).hypot(s.v - track.s0_px.v)) {
            Verdict::Confirmed => {
                track.confirmation = None;
                self.retaken = None;
                self.state = TrackState::Tracking;
                None
            }
            Verdict::Pending => None,
            Verdict::Dropped(reason) => {
                let c = reported_centre(&self.camera, track);
                let b = track.support_bbox.map(|b| enclosing(b, c));
                self.suppressed = b.map(|b| (b, self.frame + 1 + rule.suppression_frames));
                // A look-alike that stands still: the object it was taken back as is forgotten.
                self.retaken = None;
                Some(reason)
            }
        }
    }

    /// Ends the track with `reason`. A track never confirmed by its motion is not
    /// remembered (its appearance may be the background's): the object it was taken back
    /// as, if any, is searched for again.
    pub(super) fn lose(&mut self, reason: LossReason) {
        match self.track.take() {
            Some(track) if track.confirmation.is_none() => self.remember(track),
            Some(_) => self.lost_object = self.retaken.take().or(self.lost_object.take()),
            None => {}
        }
        self.candidate = None;
        self.primed = false;
        self.state = TrackState::Lost(reason);
    }
}

/// The box `[u0, v0, u1, v1]` grown to hold the point `c` too (a track's reported centre
/// may lie off its support).
pub(super) fn enclosing([u0, v0, u1, v1]: [usize; 4], c: PixelPoint) -> [usize; 4] {
    let (u, v) = (c.u.round().max(0.0) as usize, c.v.round().max(0.0) as usize);
    [u0.min(u), v0.min(v), u1.max(u), v1.max(v)]
}
