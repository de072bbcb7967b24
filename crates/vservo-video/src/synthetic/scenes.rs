//! Scene presets for trackers that must keep their object: a walker (a torso with swinging
//! legs and arms) over a photograph, standing still for a while (`walker`), crossed in front
//! by a second walker (`crossing`), passing behind a still post near the image's side where
//! the `vservo eptz` view is at its pan limit (`post`), entering from an image edge, leaving
//! and coming back (`enter`).
//!
//! # The target and its truth
//!
//! The target is the walker's **torso**, its dominant part: a textured rectangle facing the
//! camera. Its truth outline ([`TruthRow::corners`]) is the torso's projected quadrilateral
//! and its centre ([`TruthRow::centre`]) the torso's centre; the legs and arms are separate
//! strips hinged at the hips and shoulders, swinging as pendulums
//! (`θ = θₘ m sin(2π d / stride)`, `d` the path walked, `m` the share of the nearby frames in
//! which the walker moves, so the limbs come to rest when it stands). They are a little
//! behind the torso (scaled so they project as if at its depth): they never hide it.
//!
//! - `visible_share` = torso pixels seen (the renderer's label buffer) over the pixels
//!   whose centre is inside its outline in an unbounded image: what the post, the other
//!   walker and the image edges leave of it.
//! - `in_sight` = `visible_share >= IN_SIGHT_SHARE` (half the torso).
//! - `in_image_share` = the same count inside the image over that in an unbounded image
//!   (the image edges only).
//! - `occluded` = something in front hides more than 2 % of the torso (pixels inside the
//!   outline and the image but not seen).
//! - `standing` = the torso's centre is where it was at the previous frame (frame 0: where
//!   it is at frame 1).
//! - the distractor's (second walker's torso) centre and outline, where there is one.
//!
//! Positions are given as fractions of the image's width and height and times as fractions
//! of the run, so a shorter or smaller video (for tests) has the same events; sizes are in
//! metres, so they scale with the image (a fixed field of view).

use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::image::GrayImage;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};

use super::{photo_surface, shoelace, Surface, TruthRow};
use crate::error::{check_fps, VideoError};
use crate::y4m::Y4mWriter;

/// The visible share of the torso from which the target counts as in sight.
pub const IN_SIGHT_SHARE: f64 = 0.5;

/// The scene presets of [`SceneVideo::preset`], with their default frame counts.
pub const SCENE_PRESETS: &[(&str, &str, usize)] = &[
    (
        "walker",
        "a walker (torso, swinging legs and arms) walks right, stands still from 35 % to 50 % of the run, walks on",
        360,
    ),
    ("crossing", "a second walker, nearer the camera, walks left and crosses in front of the target mid-run", 300),
    (
        "post",
        "the walker passes behind a still post at 84 % of the width (the eptz view's pan limit), leaves by the \
         right edge, comes back behind the post",
        360,
    ),
    ("enter", "the walker enters from the left edge, stands, leaves by the left edge, comes back in", 360),
];

/// A point of a walker's path: at `s` (fraction of the run: frame / (frames - 1)) the torso's
/// centre is at `(x · width, y · height)` pixels. Between points the walker moves at a
/// constant speed; two points at the same place are a stand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Fraction of the run, 0 to 1, increasing along the path.
    pub s: f64,
    /// Torso centre `x`, fraction of the image width.
    pub x: f64,
    /// Torso centre `y`, fraction of the image height.
    pub y: f64,
}

/// A walker: a torso rectangle, two legs hinged at the hips, two arms at the shoulders.
#[derive(Debug, Clone)]
pub struct Walker {
    /// The torso's texture.
    pub torso: Surface,
    /// The legs' and arms' texture.
    pub limbs: Surface,
    /// Depth of the torso (metres).
    pub depth: f64,
    /// Torso width and height (metres).
    pub torso_size: (f64, f64),
    /// Leg width and length (metres).
    pub leg_size: (f64, f64),
    /// Arm width and length (metres).
    pub arm_size: (f64, f64),
    /// Leg swing amplitude (degrees); the arms swing 0.6 of it, opposite to the leg of
    /// their side.
    pub swing_deg: f64,
    /// Path walked per swing cycle (metres at the torso's depth).
    pub stride: f64,
    /// Rise of the torso when the legs pass the vertical (metres).
    pub bob: f64,
    /// The path.
    pub path: Vec<Waypoint>,
}

/// A still vertical post from the top of the image to the bottom.
#[derive(Debug, Clone)]
pub struct Post {
    /// Its texture.
    pub surface: Surface,
    /// Centre `x`, fraction of the image width.
    pub x: f64,
    /// Width (metres).
    pub width: f64,
    /// Depth (metres).
    pub depth: f64,
}

/// Photographs for the scene presets; `None` parts get generated noise textures.
#[derive(Debug, Clone, Default)]
pub struct Photos {
    /// Background plane (`grass.png`).
    pub background: Option<Surface>,
    /// The target's torso (`astronaut.png`).
    pub torso: Option<Surface>,
    /// The second walker's torso (`coffee.png`).
    pub distractor: Option<Surface>,
    /// The post (`brick.png`, a centred vertical strip of it).
    pub post: Option<Surface>,
}

impl Photos {
    /// Loads `grass.png`, `astronaut.png`, `coffee.png` and `brick.png` from `dir` where
    /// they exist (a missing file leaves its part generated; an unreadable one is an error).
    pub fn from_dir(dir: &Path) -> crate::Result<Self> {
        let load = |name: &str| -> crate::Result<Option<Surface>> {
            let path = dir.join(name);
            if path.is_file() {
                photo_surface(&path).map(Some)
            } else {
                Ok(None)
            }
        };
        let post = match load("brick.png")? {
            Some(Surface::Image { image, description }) => {
                // The post is 10 times taller than wide: a strip of the photograph of that
                // shape, so its texture is not stretched.
                let (w, h) = image.dimensions();
                let strip = (h / 10).max(1).min(w);
                let x0 = (w - strip) / 2;
                Some(Surface::Image {
                    image: GrayImage::from_fn(strip, h, |u, v| image.at(u + x0, v)),
                    description: format!("{description}, centred {strip}x{h} strip"),
                })
            }
            other => other,
        };
        Ok(Self {
            background: load("grass.png")?,
            torso: load("astronaut.png")?,
            distractor: load("coffee.png")?,
            post,
        })
    }
}

/// A projected quadrilateral and its centre (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outline {
    /// Projection of the centre.
    pub centre: (f64, f64),
    /// Corners: top-left, top-right, bottom-right, bottom-left.
    pub corners: [(f64, f64); 4],
}

/// What the scene presets add to a [`TruthRow`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SceneTruth {
    /// Share of the target's outline inside the image (0 to 1).
    pub in_image_share: f64,
    /// Whether the torso's centre is where it was at the previous frame.
    pub standing: bool,
    /// The second walker's torso, where there is one.
    pub distractor: Option<Outline>,
}

/// A generated video of walkers over a background, with a post perhaps.
#[derive(Debug, Clone)]
pub struct SceneVideo {
    /// Preset name, written in the truth file.
    pub name: String,
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// Number of frames.
    pub frames: usize,
    /// Frames per second.
    pub fps: f64,
    /// Seed of the sensor noise and of the generated textures.
    pub seed: u64,
    /// Horizontal field of view (degrees).
    pub hfov_deg: f64,
    /// Standard deviation of the sensor noise (gray levels).
    pub noise_sigma: f64,
    /// Background plane's texture.
    pub background: Surface,
    /// Depth of the background plane (metres).
    pub background_depth: f64,
    /// Size of one copy of the background texture (metres).
    pub background_tile: f64,
    /// The target.
    pub target: Walker,
    /// A second walker, in front of the target where they cross.
    pub distractor: Option<Walker>,
    /// A still post.
    pub post: Option<Post>,
}

/// Where a walker's parts are at one frame.
#[derive(Debug, Clone, Copy)]
struct WalkerPose {
    /// Torso centre (pixels), bob included.
    centre: (f64, f64),
    /// Leg swing angle (radians).
    swing: f64,
}

impl SceneVideo {
    /// A preset of [`SCENE_PRESETS`] by name, `width × height`, `frames` frames (`None`: the
    /// preset's default), with `photos` where given.
    pub fn preset(
        name: &str,
        width: usize,
        height: usize,
        frames: Option<usize>,
        seed: u64,
        photos: &Photos,
    ) -> crate::Result<Self> {
        let Some(&(_, _, default_frames)) = SCENE_PRESETS.iter().find(|p| p.0 == name) else {
            return Err(VideoError::InvalidParameter {
                name: "scene video preset",
                value: name.to_string(),
                allowed: "one of walker, crossing, post, enter",
            });
        };
        let noise = |offset: u64, size: usize, correlation: f64, contrast: f64| Surface::Noise {
            seed: seed.wrapping_add(offset),
            size,
            correlation,
            contrast,
        };
        let target = Walker {
            torso: photos.torso.clone().unwrap_or_else(|| noise(101, 128, 1.5, 45.0)),
            limbs: noise(111, 64, 1.0, 40.0),
            depth: 1.5,
            torso_size: (0.16, 0.24),
            leg_size: (0.06, 0.27),
            arm_size: (0.04, 0.2),
            swing_deg: 25.0,
            stride: 0.45,
            bob: 0.006,
            path: Vec::new(),
        };
        let at = |s: f64, x: f64, y: f64| Waypoint { s, x, y };
        let mut video = Self {
            name: name.to_string(),
            width,
            height,
            frames: frames.unwrap_or(default_frames),
            fps: 25.0,
            seed,
            hfov_deg: 60.0,
            noise_sigma: 1.0,
            background: photos.background.clone().unwrap_or_else(|| noise(202, 256, 2.5, 35.0)),
            background_depth: 3.0,
            background_tile: if photos.background.is_some() { 1.2 } else { 0.9 },
            target,
            distractor: None,
            post: None,
        };
        match name {
            "walker" => {
                video.target.path =
                    vec![at(0.0, 0.2, 0.38), at(0.35, 0.5, 0.40), at(0.5, 0.5, 0.40), at(1.0, 0.8, 0.43)];
            }
            "crossing" => {
                video.target.path = vec![at(0.0, 0.15, 0.40), at(1.0, 0.85, 0.40)];
                video.distractor = Some(Walker {
                    torso: photos.distractor.clone().unwrap_or_else(|| noise(121, 128, 3.0, 50.0)),
                    limbs: noise(131, 64, 1.5, 40.0),
                    depth: 1.3,
                    path: vec![at(0.0, 0.90, 0.45), at(1.0, 0.10, 0.45)],
                    ..video.target.clone()
                });
            }
            "post" => {
                video.target.path = vec![
                    at(0.0, 0.40, 0.40),
                    at(0.40, 1.10, 0.40),
                    at(0.52, 1.10, 0.40),
                    at(1.0, 0.40, 0.40),
                ];
                video.post = Some(Post {
                    surface: photos.post.clone().unwrap_or_else(|| noise(303, 64, 4.0, 30.0)),
                    x: 0.84,
                    width: 0.09,
                    depth: 1.0,
                });
            }
            "enter" => {
                video.target.path = vec![
                    at(0.0, -0.08, 0.40),
                    at(0.35, 0.45, 0.40),
                    at(0.42, 0.45, 0.40),
                    at(0.75, -0.10, 0.40),
                    at(0.85, -0.10, 0.40),
                    at(1.0, 0.35, 0.40),
                ];
            }
            _ => unreachable!("checked against SCENE_PRESETS"),
        }
        Ok(video)
    }

    /// Focal length (pixels) from the horizontal field of view.
    pub fn focal_px(&self) -> f64 {
        0.5 * self.width as f64 / (0.5 * self.hfov_deg.to_radians()).tan()
    }

    fn principal_point(&self) -> (f64, f64) {
        ((self.width as f64 - 1.0) / 2.0, (self.height as f64 - 1.0) / 2.0)
    }

    fn check(&self) -> crate::Result<()> {
        check_fps(self.fps)?;
        let invalid =
            |name, value: String, allowed| Err(VideoError::InvalidParameter { name, value, allowed });
        if self.frames < 2 {
            return invalid("frame count", self.frames.to_string(), "at least 2");
        }
        if self.width < 16 || self.height < 16 {
            return invalid("image size", format!("{}x{}", self.width, self.height), "at least 16x16");
        }
        if !(self.hfov_deg > 1.0 && self.hfov_deg < 170.0) {
            return invalid(
                "horizontal field of view",
                self.hfov_deg.to_string(),
                "between 1 and 170 degrees",
            );
        }
        for w in std::iter::once(&self.target).chain(self.distractor.as_ref()) {
            let increasing = w.path.windows(2).all(|p| p[1].s >= p[0].s);
            if w.path.is_empty() || !increasing {
                return invalid("walker path", format!("{} points", w.path.len()), "points in increasing s");
            }
            if !(w.depth > 0.0 && w.depth < self.background_depth) {
                return invalid("walker depth", w.depth.to_string(), "between 0 and the background's depth");
            }
        }
        if !(self.noise_sigma.is_finite() && self.noise_sigma >= 0.0) {
            return invalid("noise sigma", self.noise_sigma.to_string(), "a finite value >= 0");
        }
        Ok(())
    }

    /// Torso centre before the bob, pixels, at frame `i`.
    fn path_px(&self, w: &Walker, i: usize) -> (f64, f64) {
        let s = i.min(self.frames - 1) as f64 / (self.frames - 1) as f64;
        let (width, height) = (self.width as f64, self.height as f64);
        let first = w.path[0];
        let mut p = (first.x, first.y);
        for seg in w.path.windows(2) {
            let (a, b) = (seg[0], seg[1]);
            if s >= b.s {
                p = (b.x, b.y);
            } else if s > a.s {
                let t = (s - a.s) / (b.s - a.s);
                p = (a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t);
                break;
            }
        }
        (p.0 * width, p.1 * height)
    }

    /// Path walked (pixels) from frame 0 to frame `i`.
    fn walked_px(&self, w: &Walker, i: usize) -> f64 {
        (1..=i).map(|k| dist(self.path_px(w, k), self.path_px(w, k - 1))).sum()
    }

    /// Whether the walker moves between frames `j` and `j + 1`.
    fn moving(&self, w: &Walker, j: usize) -> bool {
        let j = j.min(self.frames - 2);
        self.path_px(w, j + 1) != self.path_px(w, j)
    }

    fn pose(&self, w: &Walker, i: usize) -> WalkerPose {
        // The share of the frames within ±frames/60 in which it moves: the limbs slow to rest
        // over a few frames as it stops.
        let reach = (self.frames / 60).max(1);
        let window = i.saturating_sub(reach)..=(i + reach);
        let n = window.clone().count() as f64;
        let m = window.filter(|&j| self.moving(w, j)).count() as f64 / n;
        let f = self.focal_px();
        let phase = 2.0 * PI * self.walked_px(w, i) / (w.stride * f / w.depth);
        let (x, y) = self.path_px(w, i);
        let bob = w.bob * f / w.depth * m * phase.cos().powi(2);
        WalkerPose { centre: (x, y - bob), swing: w.swing_deg.to_radians() * m * phase.sin() }
    }

    /// The target's leg swing angle at frame `i` (degrees; the left leg's, the right one
    /// swings the other way).
    pub fn target_swing_deg(&self, i: usize) -> f64 {
        self.pose(&self.target, i).swing.to_degrees()
    }

    /// The torso's outline at a pose.
    fn torso_outline(&self, w: &Walker, p: &WalkerPose) -> Outline {
        let f = self.focal_px();
        let (hw, hh) = (0.5 * w.torso_size.0 * f / w.depth, 0.5 * w.torso_size.1 * f / w.depth);
        let (x, y) = p.centre;
        Outline {
            centre: p.centre,
            corners: [(x - hw, y - hh), (x + hw, y - hh), (x + hw, y + hh), (x - hw, y + hh)],
        }
    }

    /// The walker's patches: torso first, then legs and arms.
    fn walker_patches(
        &self,
        w: &Walker,
        p: &WalkerPose,
        torso: &Arc<Texture>,
        limbs: &Arc<Texture>,
    ) -> crate::Result<Vec<Patch>> {
        let f = self.focal_px();
        let (u0, v0) = self.principal_point();
        let z = w.depth;
        let (cx, cy) = ((p.centre.0 - u0) * z / f, (p.centre.1 - v0) * z / f);
        let (tw, th) = w.torso_size;
        let mut patches = vec![Patch::rectangle(torso.clone(), tw, th, Isometry3::translation(cx, cy, z))?];
        // Limbs 2 cm behind the torso, scaled by k so they project as if at its depth.
        let zl = z + 0.02;
        let k = zl / z;
        let limb = |hinge: (f64, f64), size: (f64, f64), angle: f64| -> crate::Result<Patch> {
            let (s, c) = angle.sin_cos();
            let half = 0.5 * size.1;
            let centre = (cx + hinge.0 - s * half, cy + hinge.1 + c * half);
            let pose = Isometry3::from_parts(
                Translation3::new(k * centre.0, k * centre.1, zl),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle),
            );
            Ok(Patch::rectangle(limbs.clone(), k * size.0, k * size.1, pose)?)
        };
        let (lw, _) = w.leg_size;
        let (aw, _) = w.arm_size;
        let hip = (0.25 * tw, 0.5 * th - 0.5 * lw);
        let shoulder = (0.5 * tw + 0.5 * aw, -0.5 * th + 0.5 * aw);
        patches.push(limb((-hip.0, hip.1), w.leg_size, p.swing)?);
        patches.push(limb((hip.0, hip.1), w.leg_size, -p.swing)?);
        patches.push(limb((-shoulder.0, shoulder.1), w.arm_size, -0.6 * p.swing)?);
        patches.push(limb((shoulder.0, shoulder.1), w.arm_size, 0.6 * p.swing)?);
        Ok(patches)
    }

    fn post_patch(&self, post: &Post, texture: &Arc<Texture>) -> crate::Result<Patch> {
        let f = self.focal_px();
        let (u0, _) = self.principal_point();
        let z = post.depth;
        let height = (self.height as f64 + 8.0) * z / f;
        Ok(Patch::rectangle(
            texture.clone(),
            post.width,
            height,
            Isometry3::translation((post.x * self.width as f64 - u0) * z / f, 0.0, z),
        )?)
    }

    /// Renders every frame, giving each with its truth to `sink` in order; returns the
    /// truth of all frames.
    pub fn render_each(
        &self,
        mut sink: impl FnMut(&GrayImage, &TruthRow) -> crate::Result<()>,
    ) -> crate::Result<Vec<TruthRow>> {
        self.check()?;
        let (w32, h32) = (u32::try_from(self.width), u32::try_from(self.height));
        let (Ok(w32), Ok(h32)) = (w32, h32) else {
            return Err(VideoError::InvalidParameter {
                name: "image size",
                value: format!("{}x{}", self.width, self.height),
                allowed: "below 2^32 pixels a side",
            });
        };
        let camera = CameraIntrinsics::centred(self.focal_px(), w32, h32)?;
        let settings = RenderSettings {
            background: 128.0,
            noise_sigma: self.noise_sigma,
            noise_seed: self.seed,
            labels: true,
            ..RenderSettings::default()
        };
        let mut renderer = Renderer::new(camera, settings)?;
        let background = Patch::infinite_plane(
            Arc::new(self.background.texture()?),
            self.background_tile,
            self.background_tile,
            Isometry3::translation(0.0, 0.0, self.background_depth),
        )?;
        let post = match &self.post {
            Some(p) => Some(self.post_patch(p, &Arc::new(p.surface.texture()?))?),
            None => None,
        };
        let target_textures =
            (Arc::new(self.target.torso.texture()?), Arc::new(self.target.limbs.texture()?));
        let distractor_textures = match &self.distractor {
            Some(d) => Some((Arc::new(d.torso.texture()?), Arc::new(d.limbs.texture()?))),
            None => None,
        };
        let identity = Isometry3::identity();
        let mut truth = Vec::with_capacity(self.frames);
        for i in 0..self.frames {
            let mut scene = Scene::new();
            scene.push(background.clone());
            if let Some(p) = &post {
                scene.push(p.clone());
            }
            let pose = self.pose(&self.target, i);
            let target_label = u16::try_from(scene.len() + 1).unwrap_or(u16::MAX);
            for patch in self.walker_patches(&self.target, &pose, &target_textures.0, &target_textures.1)? {
                scene.push(patch);
            }
            let distractor = match (&self.distractor, &distractor_textures) {
                (Some(d), Some((torso, limbs))) => {
                    let p = self.pose(d, i);
                    for patch in self.walker_patches(d, &p, torso, limbs)? {
                        scene.push(patch);
                    }
                    Some(self.torso_outline(d, &p))
                }
                _ => None,
            };
            // Each frame's noise from its own seed: a frame does not depend on the others.
            renderer.reseed(self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(i as u64));
            renderer.render(&scene, &identity, 0.0)?;
            let visible_px =
                renderer.labels().map_or(0, |l| l.as_slice().iter().filter(|&&x| x == target_label).count());
            let outline = self.torso_outline(&self.target, &pose);
            let area_px = shoelace(&outline.corners);
            // Shares as pixel counts (pixel centres inside the outline), so that a torso
            // nothing hides has a share of exactly 1.
            let (whole, in_image) = self.pixels_inside(&outline);
            let visible_share = if whole == 0 { 0.0 } else { (visible_px as f64 / whole as f64).min(1.0) };
            let in_image_share = if whole == 0 { 0.0 } else { in_image as f64 / whole as f64 };
            let hidden = in_image.saturating_sub(visible_px);
            let standing = if i == 0 {
                !self.moving(&self.target, 0)
            } else {
                self.path_px(&self.target, i) == self.path_px(&self.target, i - 1)
            };
            let row = TruthRow {
                frame: i,
                time: i as f64 / self.fps,
                centre: outline.centre,
                corners: outline.corners,
                area_px,
                visible_px,
                visible_share,
                turn_deg: 0.0,
                scale: 1.0,
                occluded: hidden as f64 > 0.02 * whole as f64,
                in_sight: visible_share >= IN_SIGHT_SHARE,
                scene: Some(SceneTruth { in_image_share, standing, distractor }),
            };
            sink(renderer.image(), &row)?;
            truth.push(row);
        }
        Ok(truth)
    }

    /// Pixel centres inside an axis-aligned outline: all of them (an unbounded image), and
    /// those inside the image.
    fn pixels_inside(&self, o: &Outline) -> (usize, usize) {
        let [(x0, y0), _, (x1, y1), _] = o.corners;
        let count = |a: f64, b: f64| (b.floor() - a.ceil() + 1.0).max(0.0) as usize;
        let (w, h) = (self.width as f64 - 1.0, self.height as f64 - 1.0);
        let whole = count(x0, x1) * count(y0, y1);
        let in_image = count(x0.max(0.0), x1.min(w)) * count(y0.max(0.0), y1.min(h));
        (whole, in_image)
    }

    /// Renders every frame into memory.
    pub fn render(&self) -> crate::Result<(Vec<GrayImage>, Vec<TruthRow>)> {
        let mut frames = Vec::with_capacity(self.frames);
        let truth = self.render_each(|image, _| {
            frames.push(image.clone());
            Ok(())
        })?;
        Ok((frames, truth))
    }

    /// Renders every frame straight into `writer` (of this video's size).
    pub fn write_y4m<W: std::io::Write>(&self, writer: &mut Y4mWriter<W>) -> crate::Result<Vec<TruthRow>> {
        self.render_each(|image, _| writer.write_gray(image))
    }

    /// The truth file's header comment: what was generated, with every parameter.
    pub fn describe(&self) -> Vec<String> {
        let f = self.focal_px();
        let (u0, _) = self.principal_point();
        let mut lines = vec![
            format!(
                "vservo synthetic scene `{}`: {}x{} pixels, {} frames at {} fps",
                self.name, self.width, self.height, self.frames, self.fps
            ),
            format!(
                "still camera, horizontal field of view {} deg (focal {f:.3} px), principal point at the image centre; \
                 pixel (0,0) = centre of the top-left pixel; sensor noise sigma {} (seed {})",
                self.hfov_deg, self.noise_sigma, self.seed
            ),
            format!(
                "background: plane at {} m, tile {} m, texture: {}",
                self.background_depth,
                self.background_tile,
                self.background.describe()
            ),
        ];
        let mut walker = |role: &str, w: &Walker| {
            let px = f / w.depth;
            lines.push(format!(
                "{role}: walker at {} m, torso {}x{} m ({:.1}x{:.1} px), legs {}x{} m, arms {}x{} m behind it, \
                 leg swing {} deg x sin(2 pi d / {} m) (arms 0.6 of it, opposite), bob {} m",
                w.depth,
                w.torso_size.0,
                w.torso_size.1,
                w.torso_size.0 * px,
                w.torso_size.1 * px,
                w.leg_size.0,
                w.leg_size.1,
                w.arm_size.0,
                w.arm_size.1,
                w.swing_deg,
                w.stride,
                w.bob
            ));
            lines.push(format!(
                "{role} torso texture: {}; limbs: {}",
                w.torso.describe(),
                w.limbs.describe()
            ));
            let points: Vec<String> = w
                .path
                .iter()
                .map(|p| {
                    format!(
                        "frame {:.0}: ({:.0}, {:.0}) px",
                        p.s * (self.frames - 1) as f64,
                        p.x * self.width as f64,
                        p.y * self.height as f64
                    )
                })
                .collect();
            lines.push(format!("{role} torso path (constant speed between points): {}", points.join("; ")));
        };
        walker("target", &self.target);
        if let Some(d) = &self.distractor {
            walker("distractor (in front)", d);
        }
        if let Some(p) = &self.post {
            lines.push(format!(
                "post: still strip {} m wide at {} m ({:.1} px), centre x {:.1} px, top to bottom, texture: {}",
                p.width,
                p.depth,
                p.width * f / p.depth,
                p.x * self.width as f64,
                p.surface.describe()
            ));
            // The eptz view (`--view-hfov V` inside this camera's field) pans at most to
            // hfov/2 - V/2: its centre reaches x = u0 ± f tan of that.
            let reach = f * ((0.5 * self.hfov_deg - 15.0).to_radians()).tan();
            lines.push(format!(
                "eptz with --view-hfov 30: the view's centre reaches x in [{:.1}, {:.1}] px (pan limit {} deg)",
                u0 - reach,
                u0 + reach,
                0.5 * self.hfov_deg - 15.0
            ));
        }
        lines.push(format!(
            "target = the torso (dominant part): cx,cy and corners are its centre and projected outline; \
             visible_share = torso pixels seen / pixel centres inside its outline (post, other walker and image \
             edges hide it); in_sight = visible_share >= {IN_SIGHT_SHARE}; in_image_share = pixel centres inside \
             the outline and the image / inside the outline; occluded = more than 2 % of the torso hidden by \
             something in front; standing = torso centre unchanged since the previous \
             frame; d_* = the distractor's torso centre and corners"
        ));
        lines
    }
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}
