//! Finding the object and starting its track: detection by differencing, confirmed by two
//! successive detections; the region made whole (`RegionRefinement`) and eroded; a track
//! started from it, or from a caller's region, `confirming` until it moves when asked
//! (`MotionConfirmation`); detections where a track was just dropped as never moved ignored.

use super::*;

impl Tracker {
    /// Detection by differencing, confirmed by two successive detections that agree.
    /// After a loss with an appearance model, the lost object is searched for instead, until
    /// it is found again or forgotten.
    pub(super) fn detect(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        rotation: Vector2<f64>,
    ) -> Result<bool> {
        if self.lost_object.is_some() {
            if let Some(started) = self.reacquire(previous, image, dt, rotation)? {
                return Ok(started);
            }
        }
        let found =
            self.moving_region(previous, image)?.filter(|o| !self.is_suppressed(o.centre_of_gravity()));
        let confirmed = self.confirms(found.as_ref());
        self.candidate = found.clone();
        let (true, Some(found)) = (confirmed, found) else { return Ok(false) };
        let (g, region, warm) = self.refine_detection(previous, image, found)?;
        let mask = self.eroded_support(&region);
        self.start_track(mask, Some(g), Some(dt))?;
        self.retaken = None;
        if let Some(t) = &mut self.track {
            t.warm = warm;
            t.from_detection = true;
        }
        self.await_confirmation();
        Ok(true)
    }

    /// A track the tracker started itself (detected or taken back) is to be confirmed by
    /// its own motion, when asked (see [`MotionConfirmation`]).
    pub(super) fn await_confirmation(&mut self) {
        if let (Some(_), Some(t)) = (self.config.motion_confirmation, &mut self.track) {
            t.confirmation = Some(Confirmation::default());
            self.state = TrackState::Confirming;
        }
    }

    /// Whether a found centre `g` lies where a track was just dropped as never moved: inside
    /// that support's box, within the suppression's frames.
    pub(super) fn is_suppressed(&self, g: PixelPoint) -> bool {
        let Some(([u0, v0, u1, v1], until)) = self.suppressed else { return false };
        self.frame < until && (u0 as f64..=u1 as f64).contains(&g.u) && (v0 as f64..=v1 as f64).contains(&g.v)
    }

    /// The largest region that changed from `previous` to `image` (inside the detection
    /// window, if any).
    pub(super) fn moving_region(
        &self,
        previous: &GrayImage,
        image: &GrayImage,
    ) -> Result<Option<MovingObject>> {
        let Some(window) = self.config.detection_window else {
            return detect_moving_object(previous, image, &self.config.detection);
        };
        let crop = |im: &GrayImage| crop_image(im, window);
        let (a, b) = (crop(previous)?, crop(image)?);
        detect_moving_object(&a, &b, &self.config.detection)?
            .map(|o| {
                let (w, h) = image.dimensions();
                let (u0, v0, cw, ch) = window;
                let small = o.mask();
                let mask = Image::from_fn(w, h, |u, v| {
                    (u0..u0 + cw).contains(&u) && (v0..v0 + ch).contains(&v) && small.at(u - u0, v - v0)
                });
                MovingObject::from_mask(mask, o.changed_pixels())
            })
            .transpose()
            .map(Option::flatten)
    }

    /// Whether `found` confirms the last frame's candidate. While the object starts moving,
    /// the changed region is only part of it: a detection is accepted once two successive
    /// ones agree (areas within 20 %, centres of gravity close).
    pub(super) fn confirms(&self, found: Option<&MovingObject>) -> bool {
        let (Some(a), Some(b)) = (&self.candidate, found) else { return false };
        let (ga, gb) = (a.centre_of_gravity(), b.centre_of_gravity());
        let ratio = a.area() as f64 / b.area() as f64;
        let distance = self.config.confirmation_distance.unwrap_or(0.5 * (b.area() as f64).sqrt());
        (0.8..1.25).contains(&ratio) && (ga.u - gb.u).hypot(ga.v - gb.v) < distance
    }

    /// The detected region's centre, the region made whole by the motion's evidence, and the
    /// motion estimated over it (see [`RegionRefinement`] and
    /// [`TrackerConfig::half_displacement_correction`]).
    pub(super) fn refine_detection(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        found: MovingObject,
    ) -> Result<(PixelPoint, SupportMask, Option<MotionModel>)> {
        let mut g = found.centre_of_gravity();
        let mut region = found.into_mask();
        if !self.config.half_displacement_correction && self.config.refinement.is_none() {
            return Ok((g, region, None));
        }
        let support = mask_to_gray(&erode_mask(&region, self.config.support_erosion));
        // Kept as is if the estimate fails.
        let Ok(e) = self.estimator.estimate(previous, image, Some(&support), None) else {
            return Ok((g, region, None));
        };
        let model = *e.model();
        if let Some(r) = self.config.refinement {
            let d = |u, v| model.displacement(u, v);
            if let Some(refined) = refine_region(previous, image, &region, d, r.margin, r.tau)? {
                if let Some(c) = centre_of_gravity(&refined) {
                    g = c;
                    region = refined;
                }
            }
        }
        if self.config.half_displacement_correction {
            // The changed region is the union of the object's footprints in both images: its
            // centre of gravity lies midway between the two positions. Half the displacement
            // estimated over it moves it onto the current one.
            let (du, dv) = model.displacement(g.u, g.v);
            g = PixelPoint::new(g.u + 0.5 * du, g.v + 0.5 * dv);
        }
        self.primed = true;
        Ok((g, region, Some(model)))
    }

    /// The support of a detected region: eroded off its rim, but not at the cost of the
    /// region (a thin one, the edges of a smooth object, is eroded less).
    pub(super) fn eroded_support(&self, region: &SupportMask) -> SupportMask {
        let area = region.as_slice().iter().filter(|&&b| b).count();
        let keep = self.config.loss.min_support_area.max(area / 4);
        let mut radius = self.config.support_erosion;
        let mut mask = erode_mask(region, radius);
        while radius > 0 && mask.as_slice().iter().filter(|&&b| b).count() < keep {
            radius -= 1;
            mask = erode_mask(region, radius);
        }
        mask
    }

    /// Starts a track on `mask`, centred at `centre` (its centre of gravity if `None`).
    pub(super) fn start_track(
        &mut self,
        mask: SupportMask,
        centre: Option<PixelPoint>,
        dt: Option<f64>,
    ) -> Result<()> {
        let area = mask.as_slice().iter().filter(|&&b| b).count();
        let g = match centre {
            Some(g) => g,
            None => centre_of_gravity(&mask).ok_or(Error::InvalidParameter {
                name: "initial region",
                value: 0.0,
                allowed: "a region with at least one pixel inside the image",
            })?,
        };
        let period = self.config.nominal_frame_period.or(dt).or(self.period);
        self.period = period;
        let filters = match period {
            Some(p) => self.config.filter.filters(p)?,
            // The period is not known before the second frame: the filter starts then.
            None => Filters::None,
        };
        let support_gray = mask_to_gray(&mask);
        let (mask_w, mask_h) = mask.dimensions();
        self.track = Some(Track {
            s0_px: g,
            position: IntegratedPosition::new(self.camera.to_normalized(g))?,
            transport: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            initial_bbox: mask_bounding_box(&mask),
            support_bbox: mask_bounding_box(&mask),
            support: mask.clone(),
            support_gray,
            support_area: area,
            initial_support: mask,
            filters,
            warm: None,
            scales: std::collections::VecDeque::with_capacity(SCALE_HISTORY),
            evidence: Vec::new(),
            centre_offset: (0.0, 0.0),
            left_out: None,
            gated: None,
            hidden: 0,
            own: 0,
            gate_filter: self.config.motion_gate.as_ref().map(GatePredictor::new).transpose()?,
            template: self.config.appearance.map(|_| Template::new(mask_w, mask_h)),
            confirmed: None,
            confirmation: None,
            from_detection: false,
        });
        if let (Some(g), Some(t)) = (self.config.support_growth, &mut self.track) {
            // The detected pixels start inside, by as much as one frame's evidence can take away.
            t.evidence = t
                .initial_support
                .as_slice()
                .iter()
                .map(|&b| if b { g.threshold + g.limit } else { 0.0 })
                .collect();
        }
        self.candidate = None;
        self.state = TrackState::Tracking;
        Ok(())
    }
}
