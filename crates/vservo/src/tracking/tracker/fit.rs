//! One tracking step's robust fit: the motion over the support, the pixels following the
//! background left out (`OcclusionRejection`), the fit gated by the predicted motion
//! (`MotionGate`) and refitted without another motion's pixels, and the robust scale judged
//! against its usual value.

use super::*;

impl Tracker {
    /// One tracking step from `previous` to `image`: the track is taken out while the step
    /// runs, and put back unless the step lost it.
    pub(super) fn track_step(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        camera_rotation: Vector2<f64>,
        update: &mut TrackUpdate,
    ) -> Result<()> {
        let mut track = self.track.take().expect("tracking has a track");
        let frame = StepFrame { previous, image, dt, camera_rotation };
        match self.step(&mut track, &frame, update).map(|r| r.or_else(|| self.settle(&mut track))) {
            Ok(None) => {
                self.track = Some(track);
                Ok(())
            }
            Ok(Some(reason)) => {
                self.track = Some(track);
                self.lose(reason);
                Ok(())
            }
            Err(e) => {
                self.track = Some(track);
                Err(e)
            }
        }
    }

    /// The steps of one frame: the fit, the occluders left out of it, the check of its
    /// scale, the centre advanced and filtered, the support moved (and grown), the loss
    /// criteria. `Some(reason)` if the track is lost.
    pub(super) fn step(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        update: &mut TrackUpdate,
    ) -> Result<Option<LossReason>> {
        update.support_area = track.support_area;
        track.hidden = 0;
        track.own = 0;
        let expected = self.expected_displacement(track, frame);
        let (mut estimate, mut fit) = match self.first_estimate(track, frame)? {
            Ok(first) => first,
            Err(reason) => return Ok(Some(reason)),
        };
        if let Some(r) = self.config.occlusion_rejection {
            self.reject_background(track, frame, &r, &mut estimate, &mut fit)?;
        }
        if let Some(g) = self.config.motion_gate {
            if let Some(reason) = self.gate_motion(track, frame, &g, expected, &mut estimate, &mut fit)? {
                return Ok(Some(reason));
            }
            self.observe_gate(track, frame, estimate.model())?;
        }
        let visible = visible_share(track);
        let typical = usual_scale(&track.scales, self.config.motion.scale_floor);
        let scale = estimate.scale();
        let explained = self.check_scale(track, fit.as_ref(), typical, &mut estimate)?;
        if track.scales.len() == SCALE_HISTORY {
            track.scales.pop_front();
        }
        track.scales.push_back(estimate.scale());
        let model = *estimate.model();
        track.warm = Some(model);
        let fit_support = fit.as_ref().map_or(&track.support, |f| &f.0);
        let share = estimate.support_share();
        let mean_weight = mean_over(self.estimator.weights(), fit_support, track.support_bbox);
        if let Some(c) = &mut track.confirmation {
            let weights = track.support_area as f64 * mean_weight;
            c.observe(translation_variance(estimate.scale(), weights, estimate.gradient_energy()));
        }
        update.motion = Some(model);
        update.support_share = Some(share);
        update.mean_weight = Some(mean_weight);
        let previous_centre =
            self.advance_centre(track, frame, &model, fit.as_ref().map(|f| &f.0), update)?;
        let centre = self.transport_support(track, frame, &model, previous_centre);
        let (w, h) = frame.image.dimensions();
        let measures = LossMeasures {
            explained,
            scale,
            typical,
            centre,
            area: track.support_area,
            share,
            mean_weight,
            in_image_share: self.in_image_share(track),
            visible,
        };
        if let Some(reason) = judge_loss(&self.config.loss, &measures, (w, h)) {
            return Ok(Some(reason));
        }
        Ok(self.check_appearance(track, frame, update))
    }

    /// The first estimate of the frame's motion over the support, without the pixels that
    /// followed the background at the previous frame (where they were and moved on with it,
    /// see [`OcclusionRejection`]); with them if too little is left. A failure of the
    /// estimate is the loss it means.
    #[allow(clippy::type_complexity)]
    pub(super) fn first_estimate(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
    ) -> Result<std::result::Result<(MotionEstimate, Option<FitSupport>), LossReason>> {
        let StepFrame { previous, image, .. } = *frame;
        let background = self.config.occlusion_rejection.and(track.left_out.take());
        let other = track.gated.as_ref().map(|g| &g.0);
        let groups: Vec<&LeftOut> = background.iter().chain(other).filter(|l| !l.pixels.is_empty()).collect();
        let mut fit: Option<FitSupport> = (!groups.is_empty()).then(|| support_without(track, &groups));
        let gray = fit.as_ref().map_or(&track.support_gray, |f| &f.1);
        let mut estimate = if self.primed {
            self.estimator.estimate_next(image, Some(gray), track.warm.as_ref())
        } else {
            self.estimator.estimate(previous, image, Some(gray), track.warm.as_ref())
        };
        if fit.is_some() && matches!(estimate, Err(Error::Motion(_))) {
            // Too little left without them: the whole support, and the loss criteria judge it.
            fit = None;
            estimate = self.estimator.estimate_again(Some(&track.support_gray), track.warm.as_ref());
        }
        self.primed = true;
        match estimate {
            Ok(e) => Ok(Ok((e, fit))),
            Err(Error::Motion(failure)) => Ok(Err(match failure {
                MotionFailure::TooLittleTexture { .. } => LossReason::TextureGone,
                MotionFailure::TooLittleSupport { .. } => {
                    LossReason::SupportCollapsed { area: track.support_area }
                }
                other => LossReason::EstimationFailed(other),
            })),
            Err(e) => Err(e),
        }
    }

    /// The support's pixels that follow the background's motion better than the object's:
    /// when they are new (an occluder coming in) and enough, the motion is estimated again
    /// without them; all of them are left out of the next frame's first fit.
    pub(super) fn reject_background(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        rejection: &OcclusionRejection,
        estimate: &mut MotionEstimate,
        fit: &mut Option<FitSupport>,
    ) -> Result<()> {
        let StepFrame { previous, image, dt, camera_rotation } = *frame;
        let background = rotation_flow(&self.camera, camera_rotation, dt);
        let (left_out, own) =
            background_pixels(track, previous, image, estimate.model(), &background, rejection);
        track.own = own;
        let current = fit.as_ref().map_or(&track.support, |f| &f.0);
        let fresh = left_out.iter().filter(|&&i| current.as_slice()[i]).count();
        if fresh > 0 && fresh as f64 >= rejection.min_share * track.support_area as f64 {
            let (mut mask, mut gray) =
                fit.clone().unwrap_or_else(|| (track.support.clone(), track.support_gray.clone()));
            for &i in &left_out {
                mask.as_mut_slice()[i] = false;
                gray.as_mut_slice()[i] = 0;
            }
            // The same pair as the first estimate's: its pyramids are kept.
            match self.estimator.estimate_again(Some(&gray), track.warm.as_ref()) {
                Ok(e) => {
                    *estimate = e;
                    *fit = Some((mask, gray));
                }
                // Too little left without them: the estimate so far stands.
                Err(Error::Motion(_)) => {}
                Err(e) => return Err(e),
            }
        }
        let c = self.camera.to_pixel(track.position.position());
        let (bu, bv) = background(c.u, c.v);
        track.hidden += left_out.len();
        track.left_out = Some(LeftOut { pixels: left_out, shift: (bu.round() as i64, bv.round() as i64) });
        Ok(())
    }

    /// The displacement the gate's filter predicts at the centre for this frame (see
    /// [`MotionGate`]), and the background's there.
    pub(super) fn expected_displacement(&self, track: &Track, frame: &StepFrame) -> Option<(f64, f64)> {
        let m = track.gate_filter.as_ref()?.predicted()?;
        let c = self.camera.to_pixel(track.position.position());
        let (bu, bv) = rotation_flow(&self.camera, frame.camera_rotation, frame.dt)(c.u, c.v);
        Some((m.0 + bu, m.1 + bv))
    }

    /// Feeds the gate's filter with the object's own displacement of the fit kept.
    pub(super) fn observe_gate(
        &self,
        track: &mut Track,
        frame: &StepFrame,
        model: &MotionModel,
    ) -> Result<()> {
        let Some(f) = track.gate_filter.as_mut() else { return Ok(()) };
        let c = self.camera.to_pixel(track.position.position());
        let (du, dv) = model.displacement(c.u, c.v);
        let (bu, bv) = rotation_flow(&self.camera, frame.camera_rotation, frame.dt)(c.u, c.v);
        f.observe((du - bu, dv - bv))
    }

    /// The predicted motion as a gate (see [`MotionGate`]): a fit that jumped from the
    /// prediction while enough of the support still follows it is refused, the pixels of the
    /// other motion leave it and it is made again from the prediction; the other motion's
    /// pixels are found again at the next frames while it is over the support. `Some` loss
    /// when the fit made again does not follow the prediction either.
    pub(super) fn gate_motion(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        gate: &MotionGate,
        expected: Option<(f64, f64)>,
        estimate: &mut MotionEstimate,
        fit: &mut Option<FitSupport>,
    ) -> Result<Option<LossReason>> {
        let c = self.camera.to_pixel(track.position.position());
        let d = estimate.model().displacement(c.u, c.v);
        let previous_other = track.gated.take().map(|g| g.1);
        let rms = track.gate_filter.as_ref().map_or(0.0, GatePredictor::innovation_rms);
        // Jumps are judged over the fit's own noise about the prediction too.
        let judged = over_noise(gate, rms);
        let refused = expected.filter(|&e| jumped(&judged, d, e)).map(|e| {
            let like = track.warm.unwrap_or(*estimate.model());
            (e, predicted_model(&like, c, e))
        });
        // Over the whole support: the pixels left out of this frame's first fit are found again.
        let mask = &track.support;
        let background: &[usize] = track.left_out.as_ref().map_or(&[], |l| &l.pixels);
        let frames = (frame.previous, frame.image);
        let (other, others) = if let Some((_, predicted)) = &refused {
            let rivals = Rivals { own: predicted, other: estimate.model(), threshold: gate.threshold };
            let (own, others) = split_pixels(mask, track.support_bbox, frames, &rivals, background);
            let (bu, bv) = rotation_flow(&self.camera, frame.camera_rotation, frame.dt)(c.u, c.v);
            // A stop: the background's motion, fitting most of the support.
            let still = (d.0 - bu).hypot(d.1 - bv) <= gate.min_jump && estimate.support_share() >= 0.5;
            let stopped = still && own.len() < others.len() && 2 * others.len() >= track.support_area;
            if stopped || (own.len() as f64) < gate.min_share * track.support_area as f64 {
                // The whole object changed its motion, or its dominant part stopped.
                return Ok(None);
            }
            track.own = own.len();
            (*estimate.model(), others)
        } else if let Some(other) = previous_other {
            let rivals = Rivals { own: estimate.model(), other: &other, threshold: gate.threshold };
            (other, split_pixels(mask, track.support_bbox, frames, &rivals, background).1)
        } else {
            return Ok(None);
        };
        if others.is_empty() && refused.is_none() {
            // The other object has passed.
            return Ok(None);
        }
        track.hidden += others.len();
        if let Some((e, predicted)) = refused {
            if !self.refit_without(track, frame, &others, (e, &predicted), &judged, estimate, fit)? {
                return Ok(Some(LossReason::Occluded { share: visible_share(track) }));
            }
        }
        let (su, sv) = other.displacement(c.u, c.v);
        track.gated =
            Some((LeftOut { pixels: others, shift: (su.round() as i64, sv.round() as i64) }, other));
        Ok(None)
    }

    /// The fit made again without `others`, from the predicted motion: kept (true) if it
    /// follows the prediction.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn refit_without(
        &mut self,
        track: &Track,
        frame: &StepFrame,
        others: &[usize],
        (expected, predicted): ((f64, f64), &MotionModel),
        gate: &MotionGate,
        estimate: &mut MotionEstimate,
        fit: &mut Option<FitSupport>,
    ) -> Result<bool> {
        let (mut mask, mut gray) =
            fit.clone().unwrap_or_else(|| (track.support.clone(), track.support_gray.clone()));
        for &i in others {
            mask.as_mut_slice()[i] = false;
            gray.as_mut_slice()[i] = 0;
        }
        let c = self.camera.to_pixel(track.position.position());
        match self.estimator.estimate(frame.previous, frame.image, Some(&gray), Some(predicted)) {
            Ok(e) if !jumped(gate, e.model().displacement(c.u, c.v), expected) => {
                *estimate = e;
                *fit = Some((mask, gray));
                Ok(true)
            }
            Ok(_) | Err(Error::Motion(_)) => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// The share of the support the motion explains at the track's usual scale (1 when the
    /// robust scale did not jump).
    ///
    /// The robust scale adapts to the residuals: when the motion stops explaining the
    /// support (the object jumped, the frame changed) the weights stay high but the scale
    /// jumps. So does it when an occluder appears over part of the support, and then the
    /// estimate itself is pulled. Either way the estimate is made again with the scale capped
    /// at twice the track's usual one: the occluder's pixels are then rejected, and the track
    /// is lost only if too little of the support follows the motion at that scale.
    pub(super) fn check_scale(
        &mut self,
        track: &Track,
        fit: Option<&FitSupport>,
        typical: f64,
        estimate: &mut MotionEstimate,
    ) -> Result<f64> {
        if estimate.scale() <= self.config.loss.max_scale_ratio * typical {
            return Ok(1.0);
        }
        let (fit_support, fit_gray) = fit.map_or((&track.support, &track.support_gray), |f| (&f.0, &f.1));
        let ceiling = (2.0 * typical).max(self.config.motion.scale_floor);
        self.estimator.set_scale_ceiling(ceiling)?;
        let again = self.estimator.estimate_again(Some(fit_gray), track.warm.as_ref());
        self.estimator.set_scale_ceiling(f64::INFINITY)?;
        // Kept only if it goes on with the object's motion: a support left on a still
        // background (the object jumped away) is explained too, by no motion at all.
        let c0 = self.camera.to_pixel(track.position.position());
        let before = track.warm.map(|m| m.displacement(c0.u, c0.v));
        Ok(match again {
            Ok(e) => {
                let (du, dv) = e.model().displacement(c0.u, c0.v);
                let continues =
                    before.is_none_or(|(bu, bv)| (du - bu).hypot(dv - bv) <= 2.0_f64.max(0.5 * bu.hypot(bv)));
                let c = e.scale();
                *estimate = e;
                if continues {
                    explained_share(self.estimator.weights(), fit_support, track.support_bbox, c, ceiling)
                } else {
                    0.0
                }
            }
            Err(_) => 0.0,
        })
    }
}

/// The share of the support's pixels that tell the motions apart (by the margins of
/// [`OcclusionRejection`] and [`MotionGate`]) that followed the object's motion at this frame
/// rather than the background's or another object's; 1 when less than [`MIN_EVIDENCE`] of the
/// support tells them apart (the object moves as the background does).
pub(super) fn visible_share(track: &Track) -> f64 {
    let told = track.own + track.hidden;
    if (told as f64) < MIN_EVIDENCE * track.support_area as f64 {
        return 1.0;
    }
    track.own as f64 / told as f64
}

/// Smallest share of the support telling the motions apart for its visible share to count.
const MIN_EVIDENCE: f64 = 0.05;
