//! The centre and the support carried by the fitted motion: the centre integrated and its
//! motion filtered, the support moved (and grown, `SupportGrowth`), the reported centre
//! recentred on the grown support.

use super::*;

impl Tracker {
    /// Advances the integrated centre by the velocity of `model` (with the rotation's
    /// curvature correction when asked), and filters the object's own motion. Returns the
    /// centre before (pixels).
    pub(super) fn advance_centre(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        model: &MotionModel,
        fit_support: Option<&SupportMask>,
        update: &mut TrackUpdate,
    ) -> Result<PixelPoint> {
        let StepFrame { previous, dt, camera_rotation, .. } = *frame;
        let fit_support = fit_support.unwrap_or(&track.support);
        // Normalized velocity field: the displacement over dt.
        let n = model.to_normalized(&self.camera);
        let [a1, a2, a3, a4, a5, a6] = n.a.map(|v| v / dt);
        let [b1, b2] = n.b.map(|v| v / dt);
        let mut field = ImageMotionModel { a1, a2, a3, a4, a5, a6, b1, b2 };
        if self.config.rotation_curvature_correction && self.config.motion.model == MotionModelKind::Affine {
            let s = track.position.position();
            let d = weighted_rotation_curvature_correction(
                &self.camera,
                previous,
                self.estimator.weights(),
                fit_support,
                track.support_bbox,
                s,
                camera_rotation,
            )
            .unwrap_or_else(|| rotation_curvature_correction(&self.camera, fit_support, s, camera_rotation));
            field.a1 += d.x;
            field.a4 += d.y;
        }
        let before = track.position.position();
        let s_dot = track.position.advance(&field, dt)?;
        let l = rotation_interaction_matrix(track.position.position());
        let measured = s_dot - l * camera_rotation;
        if matches!(track.filters, Filters::None) && self.config.filter != ObjectMotionFilter::None {
            // A track started on the first frame: the period is known from the second.
            let period = *self.period.get_or_insert(dt);
            track.filters = self.config.filter.filters(period)?;
        }
        let filtered = track.filters.filter(measured)?;
        update.image_velocity = Some(s_dot);
        update.object_motion = Some(measured);
        update.object_motion_filtered = filtered;
        Ok(self.camera.to_pixel(before))
    }

    /// Moves the support to the new centre (composing the model into the transport, growing
    /// the support when asked) and recentres on it. Returns the integrated centre (pixels).
    pub(super) fn transport_support(
        &self,
        track: &mut Track,
        frame: &StepFrame,
        model: &MotionModel,
        previous_centre: PixelPoint,
    ) -> PixelPoint {
        let transport = self.config.support_transport;
        let previous_transport = track.transport;
        // Composed for every transport: the appearance template is warped by it.
        track.transport = compose(&affine_at(model, previous_centre.u, previous_centre.v), &track.transport);
        let centre = self.camera.to_pixel(track.position.position());
        if let Some(g) = self.config.support_growth {
            let background = rotation_flow(&self.camera, frame.camera_rotation, frame.dt);
            let motion = GrowthMotion { model, background: &background, previous_centre, previous_transport };
            grow_support(track, frame.previous, frame.image, &motion, &g, transport, centre);
        }
        move_support(track, transport, centre);
        track.support_area = count_in(&track.support, track.support_bbox);
        if track.from_detection && self.config.support_growth.is_some_and(|g| g.recentre) {
            track.centre_offset = recentring_offset(track, transport);
        }
        centre
    }

    /// The share of the support, moved from the first frame, that falls inside the image:
    /// its pixels inside (the support is clipped to the image) over the first frame's support
    /// scaled by the transport's change of area. 1 when the criterion is off.
    pub(super) fn in_image_share(&self, track: &Track) -> f64 {
        if self.config.loss.min_in_image_share <= 0.0 {
            return 1.0;
        }
        let first = count_in(&track.initial_support, track.initial_bbox) as f64;
        let scale = match self.config.support_transport {
            SupportTransport::Translation => 1.0,
            SupportTransport::Model => {
                let t = &track.transport;
                (t[0] * t[4] - t[1] * t[3]).abs()
            }
        };
        if first * scale <= 0.0 {
            return 1.0;
        }
        (track.support_area as f64 / (first * scale)).min(1.0)
    }
}

/// The grown support's centre of gravity less the detected centre, measured in the track's
/// first frame and carried to the current one by the transport's linear part.
///
/// In the first frame's grid the support does not move: the offset changes only as the
/// support grows. Measured on the current frame's support instead, it would carry that
/// support's placement, rounded to whole pixels (a translation by `round(s - s0)`), and the
/// reported centre would saw-tooth by up to half a pixel around the integrated one.
pub(super) fn recentring_offset(track: &Track, transport: SupportTransport) -> (f64, f64) {
    let Some(c) = centre_of_gravity(&track.initial_support) else { return track.centre_offset };
    let (du, dv) = (c.u - track.s0_px.u, c.v - track.s0_px.v);
    match transport {
        SupportTransport::Translation => (du, dv),
        SupportTransport::Model => {
            let t = &track.transport;
            (t[0] * du + t[1] * dv, t[3] * du + t[4] * dv)
        }
    }
}
