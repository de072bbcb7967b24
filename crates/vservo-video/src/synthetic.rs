//! Generated test videos whose truth is known: a still camera looking at a textured square
//! object over a textured background plane, rendered with [`vservo::render`].
//!
//! The object moves on a Lissajous path in the image, turns about the optical axis and
//! changes size (it moves in depth: at depth `Z₀ / k` it looks `k` times its size at `Z₀`).
//! Optional: a still occluder in front of it for an interval of frames, sensor noise, a
//! brightness ramp, a forced loss (a jump of the object at one frame). Each frame comes with
//! its truth ([`TruthRow`]): the object's centre and its projected corners in pixels, its
//! projected area, and the share of it that is visible.
//!
//! Pixel coordinates are the renderer's: `(0, 0)` is the centre of the top-left pixel, `x`
//! right, `y` down; the principal point is the image centre `((W-1)/2, (H-1)/2)`.

use std::f64::consts::PI;
use std::io::{self, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::image::GrayImage;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};

use crate::error::{check_fps, VideoError};
use crate::y4m::Y4mWriter;

pub mod scenes;

pub use scenes::{
    Outline, Photos, Post, SceneTruth, SceneVideo, Walker, Waypoint, IN_SIGHT_SHARE, SCENE_PRESETS,
};

/// A still occluder in front of the object during some frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Occluder {
    /// Share of the object's width it covers (from the object's left edge) at the middle
    /// frame of the interval, 0 to 1. The object moves behind it, so the share of other
    /// frames differs: [`TruthRow::visible_share`] has the measured one.
    pub share: f64,
    /// Frames during which it is there.
    pub frames: Range<usize>,
}

/// A forced loss: the object jumps sideways at a frame and stays shifted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// The first frame at the new place.
    pub frame: usize,
    /// The jump along the image's `x` (pixels at the object's nominal depth).
    pub pixels: f64,
}

/// What the object and the background are textured with.
#[derive(Debug, Clone)]
pub enum Surface {
    /// [`Texture::noise`]: seed, size (texels), correlation (texels), contrast (gray levels).
    Noise {
        /// Seed.
        seed: u64,
        /// Size (texels).
        size: usize,
        /// Correlation length (texels).
        correlation: f64,
        /// Contrast (gray levels).
        contrast: f64,
    },
    /// An image, with a line saying where it came from (written in the truth file).
    Image {
        /// The texture.
        image: GrayImage,
        /// Its origin, e.g. `photograph ../shared/data/coffee.png (centre 400x400)`.
        description: String,
    },
}

impl Surface {
    fn texture(&self) -> crate::Result<Texture> {
        Ok(match self {
            Surface::Noise { seed, size, correlation, contrast } => {
                Texture::noise(*seed, *size, *correlation, *contrast)?
            }
            Surface::Image { image, .. } => Texture::from_image(image)?,
        })
    }

    fn describe(&self) -> String {
        match self {
            Surface::Noise { seed, size, correlation, contrast } => format!(
                "generated band-limited noise (seed {seed}, {size}x{size} texels, correlation {correlation} texels, \
                 contrast {contrast} gray levels)"
            ),
            Surface::Image { description, .. } => description.clone(),
        }
    }
}

/// A generated video: the scene, the motion, and what is added to the images.
#[derive(Debug, Clone)]
pub struct SyntheticVideo {
    /// Preset or caller's name, written in the truth file.
    pub name: String,
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// Number of frames.
    pub frames: usize,
    /// Frames per second (time stamps).
    pub fps: f64,
    /// Seed of the sensor noise (textures have their own seeds).
    pub seed: u64,
    /// Horizontal field of view (degrees).
    pub hfov_deg: f64,
    /// Side of the square object (metres).
    pub object_side: f64,
    /// Nominal depth of the object (metres), where it has scale 1.
    pub object_depth: f64,
    /// Depth of the background plane (metres).
    pub background_depth: f64,
    /// Size of one copy of the background texture on its plane (metres).
    pub background_tile: f64,
    /// Amplitude of the path about the image centre, `(x, y)` pixels.
    pub amplitude: (f64, f64),
    /// Cycles of the path over the run, `(x, y)`: `x = u₀ + aₓ sin(2π cₓ s)`, `s` = frame /
    /// (frames - 1).
    pub cycles: (f64, f64),
    /// Amplitude of the turn about the optical axis (degrees): `θ = θₘ sin(2π s)`.
    pub turn_deg: f64,
    /// Relative amplitude of the size change: `k = 1 + kₘ sin(4π s)`.
    pub scale: f64,
    /// The occluder, if any.
    pub occluder: Option<Occluder>,
    /// Standard deviation of the sensor noise (gray levels).
    pub noise_sigma: f64,
    /// Gray levels added by the last frame, linearly from 0 at the first.
    pub brightness_ramp: f64,
    /// The forced loss, if any.
    pub jump: Option<Jump>,
    /// The object's texture.
    pub object: Surface,
    /// The background's texture.
    pub background: Surface,
}

/// The built-in presets of [`SyntheticVideo::preset`].
pub const PRESETS: &[(&str, &str)] = &[
    ("translate", "the object translates on a figure-of-eight path"),
    ("turn-scale", "translates, turns ±20° about the optical axis and changes size ±15 %"),
    ("occluded", "moves along a still occluder's edge that hides 35 % of it for the middle third, noise σ 2"),
    ("ramp", "translates; the brightness rises by 15 gray levels over the run, noise σ 1"),
    ("jump", "translates slowly; jumps 60 px sideways at the middle frame (forced loss)"),
    ("photo", "a photograph (or a flat-region texture) on the square, over grass, translating"),
];

impl SyntheticVideo {
    /// The common base: 640×480 or as given, 60° field of view, a 20 cm square at 1 m over
    /// a plane at 2 m, both textured with noise, translating, no additions.
    pub fn base(width: usize, height: usize, frames: usize, seed: u64) -> Self {
        Self {
            name: "custom".into(),
            width,
            height,
            frames,
            fps: 25.0,
            seed,
            hfov_deg: 60.0,
            object_side: 0.2,
            object_depth: 1.0,
            background_depth: 2.0,
            background_tile: 0.6,
            amplitude: (0.22 * width as f64, 0.15 * height as f64),
            cycles: (1.0, 2.0),
            turn_deg: 0.0,
            scale: 0.0,
            occluder: None,
            noise_sigma: 0.0,
            brightness_ramp: 0.0,
            jump: None,
            object: Surface::Noise {
                seed: seed.wrapping_add(101),
                size: 128,
                correlation: 1.5,
                contrast: 45.0,
            },
            background: Surface::Noise {
                seed: seed.wrapping_add(202),
                size: 256,
                correlation: 2.5,
                contrast: 35.0,
            },
        }
    }

    /// A preset of [`PRESETS`] by name. `photo` uses `photo` (a texture and its
    /// description) for the object and `grass` for the background when given, else
    /// [`flat_regions_texture`] and noise.
    pub fn preset(
        name: &str,
        width: usize,
        height: usize,
        frames: usize,
        seed: u64,
        photo: Option<Surface>,
        grass: Option<Surface>,
    ) -> crate::Result<Self> {
        let mut v = Self::base(width, height, frames, seed);
        v.name = name.to_string();
        match name {
            "translate" => {}
            "turn-scale" => {
                v.turn_deg = 20.0;
                v.scale = 0.15;
            }
            "occluded" => {
                // x at its extremum mid-run, so the still occluder's share stays near 35 %
                // over the interval while the object moves along its edge.
                v.amplitude.0 = 0.1 * width as f64;
                v.cycles.0 = 0.5;
                v.occluder = Some(Occluder { share: 0.35, frames: frames / 3..2 * frames / 3 });
                v.noise_sigma = 2.0;
            }
            "ramp" => {
                v.brightness_ramp = 15.0;
                v.noise_sigma = 1.0;
            }
            "jump" => {
                v.amplitude = (0.1 * width as f64, 0.08 * height as f64);
                v.jump = Some(Jump { frame: frames / 2, pixels: 60.0 });
            }
            "photo" => {
                v.object = photo.unwrap_or_else(|| Surface::Image {
                    image: flat_regions_texture(256),
                    description: "generated flat-region texture (no photograph found): a dark cup \
                                  on a light ground, large flat areas and a few edges"
                        .into(),
                });
                if let Some(g) = grass {
                    v.background = g;
                    v.background_tile = 1.0;
                }
            }
            other => {
                return Err(VideoError::InvalidParameter {
                    name: "synthetic video preset",
                    value: other.to_string(),
                    allowed: "one of translate, turn-scale, occluded, ramp, jump, photo",
                })
            }
        }
        Ok(v)
    }

    /// Focal length (pixels) from the horizontal field of view.
    pub fn focal_px(&self) -> f64 {
        0.5 * self.width as f64 / (0.5 * self.hfov_deg.to_radians()).tan()
    }

    fn intrinsics(&self) -> crate::Result<CameraIntrinsics> {
        let (w, h) = (u32::try_from(self.width), u32::try_from(self.height));
        let (Ok(w), Ok(h)) = (w, h) else {
            return Err(VideoError::InvalidParameter {
                name: "image size",
                value: format!("{}x{}", self.width, self.height),
                allowed: "below 2^32 pixels a side",
            });
        };
        Ok(CameraIntrinsics::centred(self.focal_px(), w, h)?)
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
        if !(self.scale.is_finite() && self.scale.abs() < 0.9) {
            return invalid("scale amplitude", self.scale.to_string(), "below 0.9");
        }
        if !(self.object_depth > 0.0 && self.background_depth > self.object_depth * (1.0 + self.scale.abs()))
        {
            return invalid(
                "background depth",
                self.background_depth.to_string(),
                "beyond the object at its farthest",
            );
        }
        if let Some(o) = &self.occluder {
            if !(0.0..=1.0).contains(&o.share) {
                return invalid("occluder share", o.share.to_string(), "between 0 and 1");
            }
        }
        let finite = [self.amplitude.0, self.amplitude.1, self.cycles.0, self.cycles.1, self.turn_deg]
            .iter()
            .chain([self.noise_sigma, self.brightness_ramp, self.jump.map_or(0.0, |j| j.pixels)].iter())
            .all(|x| x.is_finite());
        if !finite {
            return invalid("path, noise or ramp", "a non-finite value".into(), "finite numbers");
        }
        Ok(())
    }

    /// The object's state at frame `i`: centre `(x, y)` pixels, turn (radians), scale.
    pub fn state(&self, i: usize) -> (f64, f64, f64, f64) {
        let s = i as f64 / (self.frames.max(2) - 1) as f64;
        let (u0, v0) = ((self.width as f64 - 1.0) / 2.0, (self.height as f64 - 1.0) / 2.0);
        let mut x = u0 + self.amplitude.0 * (2.0 * PI * self.cycles.0 * s).sin();
        let y = v0 + self.amplitude.1 * (2.0 * PI * self.cycles.1 * s).sin();
        if let Some(j) = self.jump {
            if i >= j.frame {
                x += j.pixels;
            }
        }
        let turn = self.turn_deg.to_radians() * (2.0 * PI * s).sin();
        let scale = 1.0 + self.scale * (4.0 * PI * s).sin();
        (x, y, turn, scale)
    }

    /// The object's pose in the camera frame at frame `i`.
    fn object_pose(&self, i: usize) -> Isometry3<f64> {
        let (x, y, turn, scale) = self.state(i);
        let f = self.focal_px();
        let (u0, v0) = ((self.width as f64 - 1.0) / 2.0, (self.height as f64 - 1.0) / 2.0);
        let z = self.object_depth / scale;
        Isometry3::from_parts(
            Translation3::new((x - u0) * z / f, (y - v0) * z / f, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn),
        )
    }

    /// Renders every frame, giving each with its truth to `sink` in order; returns the
    /// truth of all frames.
    pub fn render_each(
        &self,
        mut sink: impl FnMut(&GrayImage, &TruthRow) -> crate::Result<()>,
    ) -> crate::Result<Vec<TruthRow>> {
        self.check()?;
        let camera = self.intrinsics()?;
        let (f, u0, v0) = (camera.px(), camera.u0(), camera.v0());
        let settings = RenderSettings {
            background: 128.0,
            noise_sigma: self.noise_sigma,
            noise_seed: self.seed,
            labels: true,
            ..RenderSettings::default()
        };
        let mut renderer = Renderer::new(camera, settings)?;
        let mut plain = Renderer::new(camera, RenderSettings { noise_sigma: 0.0, ..settings })?;
        let mut scene = Scene::new();
        let background = Arc::new(self.background.texture()?);
        scene.push(Patch::infinite_plane(
            background,
            self.background_tile,
            self.background_tile,
            Isometry3::translation(0.0, 0.0, self.background_depth),
        )?);
        let object_texture = Arc::new(self.object.texture()?);
        let object = scene.push(Patch::rectangle(
            object_texture,
            self.object_side,
            self.object_side,
            self.object_pose(0),
        )?);
        let object_label = u16::try_from(object + 1).unwrap_or(u16::MAX);
        let occluder_patch = match &self.occluder {
            Some(o) => Some(self.occluder_patch(o)?),
            None => None,
        };
        let identity = Isometry3::identity();
        let mut truth = Vec::with_capacity(self.frames);
        let mut image = GrayImage::new(self.width, self.height);
        for i in 0..self.frames {
            let time = i as f64 / self.fps;
            let pose = self.object_pose(i);
            scene.set_pose(object, pose)?;
            let count = |r: &Renderer| {
                r.labels().map_or(0, |l| l.as_slice().iter().filter(|&&x| x == object_label).count())
            };
            let occluded = self.occluder.as_ref().is_some_and(|o| o.frames.contains(&i));
            let frame_scene;
            let scene_now = match (&occluder_patch, occluded) {
                (Some(p), true) => {
                    let mut s = scene.clone();
                    s.push(p.clone());
                    frame_scene = s;
                    &frame_scene
                }
                _ => &scene,
            };
            // Each frame's noise from its own seed: a frame does not depend on the others.
            renderer.reseed(self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(i as u64));
            renderer.render(scene_now, &identity, 0.0)?;
            let visible_px = count(&renderer);
            let whole_px = if occluded {
                plain.render(&scene, &identity, 0.0)?;
                count(&plain)
            } else {
                visible_px
            };
            let ramp = self.brightness_ramp * i as f64 / (self.frames - 1) as f64;
            for (out, &p) in image.as_mut_slice().iter_mut().zip(renderer.image().as_slice()) {
                *out = (f64::from(p) + ramp).round().clamp(0.0, 255.0) as u8;
            }
            let project = |p: Point3<f64>| {
                let c = pose * p;
                (u0 + f * c.x / c.z, v0 + f * c.y / c.z)
            };
            let h = 0.5 * self.object_side;
            let corners = [
                project(Point3::new(-h, -h, 0.0)),
                project(Point3::new(h, -h, 0.0)),
                project(Point3::new(h, h, 0.0)),
                project(Point3::new(-h, h, 0.0)),
            ];
            let (_, _, turn, scale) = self.state(i);
            let row = TruthRow {
                frame: i,
                time,
                centre: project(Point3::origin()),
                corners,
                area_px: shoelace(&corners),
                visible_px,
                visible_share: if whole_px == 0 { 0.0 } else { visible_px as f64 / whole_px as f64 },
                turn_deg: turn.to_degrees(),
                scale,
                occluded,
                in_sight: false,
                scene: None,
            };
            let row = TruthRow { in_sight: row.visible_share >= IN_SIGHT_SHARE, ..row };
            sink(&image, &row)?;
            truth.push(row);
        }
        Ok(truth)
    }

    /// The occluder: a tall textured strip at 60 % of the object's depth, its right edge
    /// `share` of the object's width in from the object's left edge at the interval's
    /// middle frame.
    fn occluder_patch(&self, o: &Occluder) -> crate::Result<Patch> {
        let mid = (o.frames.start + o.frames.end.saturating_sub(1)) / 2;
        let (x, y, _, scale) = self.state(mid.min(self.frames - 1));
        let f = self.focal_px();
        let (u0, v0) = ((self.width as f64 - 1.0) / 2.0, (self.height as f64 - 1.0) / 2.0);
        let side_px = f * self.object_side * scale / self.object_depth;
        let right = x - 0.5 * side_px + o.share * side_px;
        let width_px = 2.0 * side_px;
        let height_px = 3.0 * side_px;
        let z = 0.6 * self.object_depth / (1.0 + self.scale.abs());
        let centre_x = right - 0.5 * width_px;
        let texture = Texture::noise(self.seed.wrapping_add(303), 64, 4.0, 25.0)?;
        Ok(Patch::rectangle(
            Arc::new(texture),
            width_px * z / f,
            height_px * z / f,
            Isometry3::translation((centre_x - u0) * z / f, (y - v0) * z / f, z),
        )?)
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
    pub fn write_y4m<W: Write>(&self, writer: &mut Y4mWriter<W>) -> crate::Result<Vec<TruthRow>> {
        self.render_each(|image, _| writer.write_gray(image))
    }

    /// The truth file's header comment: what was generated, with every parameter.
    pub fn describe(&self) -> Vec<String> {
        let mut lines = vec![
            format!("vservo synthetic video `{}`: {}x{} pixels, {} frames at {} fps", self.name, self.width, self.height, self.frames, self.fps),
            format!(
                "still camera, horizontal field of view {} deg (focal {:.3} px), principal point at the image centre; \
                 pixel (0,0) = centre of the top-left pixel",
                self.hfov_deg,
                self.focal_px()
            ),
            format!(
                "object: {} m square at {} m; path x = u0 + {:.2} sin(2 pi {} s), y = v0 + {:.2} sin(2 pi {} s), s = frame/(frames-1)",
                self.object_side, self.object_depth, self.amplitude.0, self.cycles.0, self.amplitude.1, self.cycles.1
            ),
            format!(
                "turn = {} deg sin(2 pi s) about the optical axis; scale = 1 + {} sin(4 pi s) (depth {} m / scale)",
                self.turn_deg, self.scale, self.object_depth
            ),
            format!("object texture: {}", self.object.describe()),
            format!(
                "background: plane at {} m, tile {} m, texture: {}",
                self.background_depth,
                self.background_tile,
                self.background.describe()
            ),
            format!(
                "sensor noise sigma {} gray levels (seed {}); brightness ramp +{} gray levels over the run",
                self.noise_sigma, self.seed, self.brightness_ramp
            ),
        ];
        if let Some(o) = &self.occluder {
            lines.push(format!(
                "occluder: still strip at {:.3} m covering {} of the object's width at frame {}, present frames {}..{}",
                0.6 * self.object_depth / (1.0 + self.scale.abs()),
                o.share,
                (o.frames.start + o.frames.end.saturating_sub(1)) / 2,
                o.frames.start,
                o.frames.end
            ));
        }
        if let Some(j) = self.jump {
            lines.push(format!("forced loss: the object jumps {} px along x at frame {}", j.pixels, j.frame));
        }
        lines.push(
            "columns: centre and corners (top-left, top-right, bottom-right, bottom-left of the texture) in pixels; \
             area_px = projected area; visible_px = object pixels seen; visible_share = visible_px over the \
             object's pixels without the occluder"
                .into(),
        );
        lines
    }
}

/// Area of a polygon (pixels²).
pub(crate) fn shoelace(corners: &[(f64, f64)]) -> f64 {
    let n = corners.len();
    let twice: f64 = (0..n)
        .map(|k| {
            let (a, b) = (corners[k], corners[(k + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum();
    0.5 * twice.abs()
}

/// The truth of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRow {
    /// Frame index.
    pub frame: usize,
    /// Time (s).
    pub time: f64,
    /// Projection of the object's centre (pixels).
    pub centre: (f64, f64),
    /// Projected corners: the texture's top-left, top-right, bottom-right, bottom-left.
    pub corners: [(f64, f64); 4],
    /// Area of the projected square (pixels²): the true mask area.
    pub area_px: f64,
    /// Pixels where the object is seen (label buffer).
    pub visible_px: usize,
    /// `visible_px` over the object's pixels had there been no occluder.
    pub visible_share: f64,
    /// Turn about the optical axis (degrees).
    pub turn_deg: f64,
    /// Scale relative to the nominal depth.
    pub scale: f64,
    /// Whether the occluder is there in this frame (scene presets: whether something in
    /// front hides more than 2 % of the target, see [`SceneTruth`]).
    pub occluded: bool,
    /// Whether the target is in sight: `visible_share >= IN_SIGHT_SHARE`
    /// ([`IN_SIGHT_SHARE`]).
    pub in_sight: bool,
    /// The scene presets' extra truth ([`SceneVideo`]); `None` for [`SyntheticVideo`].
    pub scene: Option<SceneTruth>,
}

/// The CSV header of [`write_truth_csv`].
pub const TRUTH_HEADER: &str =
    "frame,time,cx,cy,x1,y1,x2,y2,x3,y3,x4,y4,area_px,visible_px,visible_share,turn_deg,scale,occluded";

/// The columns the scene presets ([`SceneVideo`]) append to [`TRUTH_HEADER`]: `in_sight`
/// (0/1), `in_image_share` (share of the target's outline inside the image), `standing`
/// (0/1: the target's torso did not move since the previous frame), and the distractor's
/// centre and outline corners (`d_cx ... d_y4`, empty where there is none).
pub const SCENE_TRUTH_COLUMNS: &str =
    "in_sight,in_image_share,standing,d_cx,d_cy,d_x1,d_y1,d_x2,d_y2,d_x3,d_y3,d_x4,d_y4";

/// Writes `truth.csv`: `# ` comment lines, then [`TRUTH_HEADER`] and a row a frame; when the
/// first row has scene truth ([`TruthRow::scene`]), [`SCENE_TRUTH_COLUMNS`] are appended.
pub fn write_truth_csv(out: &mut impl Write, comments: &[String], rows: &[TruthRow]) -> io::Result<()> {
    for c in comments {
        writeln!(out, "# {c}")?;
    }
    let extended = rows.first().is_some_and(|r| r.scene.is_some());
    if extended {
        writeln!(out, "{TRUTH_HEADER},{SCENE_TRUTH_COLUMNS}")?;
    } else {
        writeln!(out, "{TRUTH_HEADER}")?;
    }
    for r in rows {
        write!(out, "{},{:.6},{:.4},{:.4}", r.frame, r.time, r.centre.0, r.centre.1)?;
        for (x, y) in r.corners {
            write!(out, ",{x:.4},{y:.4}")?;
        }
        write!(
            out,
            ",{:.2},{},{:.5},{:.4},{:.5},{}",
            r.area_px,
            r.visible_px,
            r.visible_share,
            r.turn_deg,
            r.scale,
            u8::from(r.occluded)
        )?;
        if extended {
            let s = r.scene.clone().unwrap_or_default();
            write!(out, ",{},{:.5},{}", u8::from(r.in_sight), s.in_image_share, u8::from(s.standing))?;
            match s.distractor {
                Some(d) => {
                    write!(out, ",{:.4},{:.4}", d.centre.0, d.centre.1)?;
                    for (x, y) in d.corners {
                        write!(out, ",{x:.4},{y:.4}")?;
                    }
                }
                None => write!(out, "{}", ",".repeat(10))?,
            }
        }
        writeln!(out)?;
    }
    Ok(())
}

/// A texture with large flat areas and a few edges, `size × size`: a dark cup with a
/// lighter inside and a handle, on a light ground with a band; 4×4 supersampled edges.
pub fn flat_regions_texture(size: usize) -> GrayImage {
    let level = |x: f64, y: f64| -> f64 {
        let r = ((x - 0.45).powi(2) + (y - 0.5).powi(2)).sqrt();
        if r < 0.2 {
            120.0
        } else if r < 0.28 || ((0.72..0.86).contains(&x) && (0.42..0.58).contains(&y)) {
            55.0
        } else if y > 0.86 {
            150.0
        } else {
            205.0
        }
    };
    GrayImage::from_fn(size, size, |u, v| {
        let mut sum = 0.0;
        for a in 0..4 {
            for b in 0..4 {
                let x = (u as f64 + (a as f64 + 0.5) / 4.0) / size as f64;
                let y = (v as f64 + (b as f64 + 0.5) / 4.0) / size as f64;
                sum += level(x, y);
            }
        }
        (sum / 16.0).round() as u8
    })
}

/// Where the shared data folder (`shared/data`, real photographs) is, if anywhere:
/// `$VSERVO_DATA`, then `../shared/data` and `../../shared/data` from the current
/// directory, then the one beside this source tree.
pub fn shared_data_dir() -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(dir) = std::env::var_os("VSERVO_DATA") {
        candidates.push(dir.into());
    }
    candidates.push("../shared/data".into());
    candidates.push("../../shared/data".into());
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    candidates.into_iter().find(|d| d.is_dir())
}

/// A photograph from `path` as a square texture: its luma, the centred largest square.
pub fn photo_surface(path: &Path) -> crate::Result<Surface> {
    let bad = |message: String| VideoError::BadImage { path: path.to_path_buf(), frame: 0, message };
    let luma = image::open(path).map_err(|e| bad(e.to_string()))?.into_luma8();
    let side = luma.width().min(luma.height());
    let (x0, y0) = ((luma.width() - side) / 2, (luma.height() - side) / 2);
    let crop = image::imageops::crop_imm(&luma, x0, y0, side, side).to_image();
    let image =
        GrayImage::from_vec(side as usize, side as usize, crop.into_raw()).map_err(|e| bad(e.to_string()))?;
    Ok(Surface::Image {
        image,
        description: format!(
            "photograph {} (luma, centred {side}x{side} square)",
            path.canonicalize().unwrap_or_else(|_| path.to_path_buf()).display()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_matches_the_rendered_object() {
        let mut v = SyntheticVideo::preset("turn-scale", 160, 120, 9, 3, None, None).unwrap();
        v.noise_sigma = 0.0;
        let (frames, truth) = v.render().unwrap();
        assert_eq!((frames.len(), truth.len()), (9, 9));
        for r in &truth {
            // Fronto-parallel square: the mean of the corners is the centre, the area is
            // the side squared, and the label count is that area to within the border.
            let mx = r.corners.iter().map(|c| c.0).sum::<f64>() / 4.0;
            let my = r.corners.iter().map(|c| c.1).sum::<f64>() / 4.0;
            assert!((mx - r.centre.0).abs() < 1e-9 && (my - r.centre.1).abs() < 1e-9);
            let side = v.focal_px() * v.object_side * r.scale / v.object_depth;
            assert!((r.area_px - side * side).abs() < 1e-6 * side * side);
            let perimeter = 4.0 * side;
            assert!((r.visible_px as f64 - r.area_px).abs() < perimeter, "{} vs {}", r.visible_px, r.area_px);
            assert_eq!(r.visible_share, 1.0);
        }
        assert!(truth.iter().any(|r| r.turn_deg > 15.0) && truth.iter().any(|r| r.turn_deg < -15.0));
        assert!(truth.iter().any(|r| r.scale > 1.14) && truth.iter().any(|r| r.scale < 0.86));
    }

    #[test]
    fn the_occluder_hides_its_share_in_the_middle_frame() {
        let v = SyntheticVideo::preset("occluded", 320, 240, 30, 5, None, None).unwrap();
        let (_, truth) = v.render().unwrap();
        let mid = &truth[(10 + 19) / 2];
        assert!(mid.occluded);
        assert!((mid.visible_share - 0.65).abs() < 0.03, "{}", mid.visible_share);
        assert!(truth[10..20].iter().all(|r| r.occluded && (0.55..0.75).contains(&r.visible_share)));
        assert!(truth[..10].iter().all(|r| !r.occluded && r.visible_share == 1.0));
        assert!(truth[20..].iter().all(|r| !r.occluded));
    }

    #[test]
    fn the_ramp_and_the_jump_are_there() {
        let mut v = SyntheticVideo::preset("ramp", 64, 48, 5, 1, None, None).unwrap();
        v.noise_sigma = 0.0;
        let (frames, _) = v.render().unwrap();
        let mean = |im: &GrayImage| {
            im.as_slice().iter().map(|&p| f64::from(p)).sum::<f64>() / im.as_slice().len() as f64
        };
        // The object moves, so compare the background-only border column.
        let col = |im: &GrayImage| (0..48).map(|y| f64::from(im.at(0, y))).sum::<f64>() / 48.0;
        assert!((col(&frames[4]) - col(&frames[0]) - 15.0).abs() < 1.0);
        assert!(mean(&frames[4]) > mean(&frames[0]) + 10.0);
        let v = SyntheticVideo::preset("jump", 320, 240, 20, 1, None, None).unwrap();
        let (_, truth) = v.render().unwrap();
        let (_, smooth) = SyntheticVideo { jump: None, ..v.clone() }.render().unwrap();
        for (a, b) in truth.iter().zip(&smooth) {
            let expected = if a.frame >= 10 { 60.0 } else { 0.0 };
            assert!((a.centre.0 - b.centre.0 - expected).abs() < 1e-9 && a.centre.1 == b.centre.1);
        }
    }

    #[test]
    fn the_photo_preset_without_photographs_uses_flat_regions() {
        let v = SyntheticVideo::preset("photo", 96, 72, 3, 1, None, None).unwrap();
        assert!(v.describe().iter().any(|l| l.contains("flat-region texture")));
        let (frames, truth) = v.render().unwrap();
        // The texture's flat ground (205) fills the object's corners.
        let (x, y) = truth[0].corners[0];
        assert_eq!(frames[0].at(x.ceil() as usize + 1, y.ceil() as usize + 1), 205);
        let texture = flat_regions_texture(64);
        let levels: std::collections::BTreeSet<u8> = texture.as_slice().iter().copied().collect();
        let flat = texture.as_slice().iter().filter(|&&p| [55, 120, 150, 205].contains(&p)).count();
        assert!(flat as f64 > 0.9 * 64.0 * 64.0 && levels.len() > 4);
    }

    #[test]
    fn unknown_presets_are_refused() {
        let err = SyntheticVideo::preset("dance", 64, 48, 5, 1, None, None).unwrap_err();
        assert!(err.to_string().contains("dance"));
    }
}
