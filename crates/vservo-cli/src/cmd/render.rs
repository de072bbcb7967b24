//! `vservo render`: the image a camera at a given pose takes of a scene file.

use std::path::{Path, PathBuf};

use clap::Args;
use nalgebra::{Isometry3, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::pose::pose_from_translation_theta_u;
use vservo::render::{RenderSettings, Renderer};

use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};
use crate::imageio::write_gray;
use crate::scene_file::load_scene;

/// Arguments of `vservo render`.
#[derive(Debug, Args)]
#[command(after_help = "\
Pose convention: --pose is the camera's pose in the world frame (w_m_c): its optical centre \
tx,ty,tz in metres and its orientation as a rotation vector θu = rx,ry,rz in radians (axis \
times angle, as ViSP's vpHomogeneousMatrix(tx,ty,tz,tux,tuy,tuz)). The camera looks along its \
+z axis, x right, y down in the image; with the default pose 0,0,0,0,0,0 it looks along the \
world's +z.

Scene file: see crates/vservo-cli/scenes/example.toml (camera, background, [[patch]] tables \
with kind = \"rectangle\" | \"plane\", width, height, position, theta_u, texture = { seed, \
scale, size, contrast } or { file = \"image.png\" } relative to the scene file, optional velocity \
twist in the patch frame).")]
pub struct RenderArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// Camera pose in the world frame: tx,ty,tz (metres),rx,ry,rz (θu rotation vector, radians).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true, default_value = "0,0,0,0,0,0")]
    pub pose: PoseArg,
    /// Output image (8-bit gray PNG, or any format the extension names).
    #[arg(long)]
    pub out: PathBuf,
    /// Time in seconds: patches with a velocity are at `w_m_p exp(velocity t)`.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub time: f64,
    /// Standard deviation of the Gaussian sensor noise, gray levels.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write the depth: 16-bit PNG, depth Z along the optical axis in millimetres
    /// (saturating at 65535), 0 where no patch is hit.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Also write the labels: 8-bit PNG, patch index + 1 in file order (saturating at 255),
    /// 0 where no patch is hit.
    #[arg(long)]
    pub labels: Option<PathBuf>,
}

/// A camera pose from the command line.
#[derive(Debug, Clone, Copy)]
pub struct PoseArg(pub [f64; 6]);

fn parse_pose(text: &str) -> Result<PoseArg, String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("`{x}`: {e}")))
        .collect::<Result<_, _>>()?;
    if values.len() != 6 {
        return Err(format!("expected 6 comma-separated numbers tx,ty,tz,rx,ry,rz, got {}", values.len()));
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!("{v} is not a finite number"));
    }
    Ok(PoseArg([values[0], values[1], values[2], values[3], values[4], values[5]]))
}

/// Runs `vservo render`.
pub fn run(args: &RenderArgs) -> CliResult<()> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        return Err(CliError::Input(format!(
            "--noise: {} is not a gray-level standard deviation >= 0",
            args.noise
        )));
    }
    if !args.time.is_finite() {
        return Err(CliError::Input(format!("--time: {} is not a finite time", args.time)));
    }
    let loaded = load_scene(&args.scene)?;
    let settings = RenderSettings {
        background: loaded.background,
        noise_sigma: args.noise,
        noise_seed: args.seed,
        depth: args.depth.is_some(),
        labels: args.labels.is_some(),
        ..RenderSettings::default()
    };
    let mut renderer =
        Renderer::new(loaded.intrinsics, settings).map_err(|e| CliError::input(&args.scene, e))?;
    let p = args.pose.0;
    let w_m_c = pose_from_translation_theta_u(Vector3::new(p[0], p[1], p[2]), Vector3::new(p[3], p[4], p[5]));
    let info = renderer.render(&loaded.scene, &w_m_c, args.time)?;
    write_gray(&args.out, renderer.image())?;
    let (w, h) = renderer.image().dimensions();
    crate::outln!("{}: {w}x{h}, {} of {} pixels on patches", args.out.display(), info.covered_pixels, w * h)?;
    if let (Some(path), Some(depth)) = (&args.depth, renderer.depth()) {
        let mm: Vec<u16> =
            depth
                .as_slice()
                .iter()
                .map(|&z| {
                    if z.is_finite() {
                        (f64::from(z) * 1000.0).round().clamp(1.0, 65535.0) as u16
                    } else {
                        0
                    }
                })
                .collect();
        write_u16(path, w, h, mm)?;
        crate::outln!("{}: depth in millimetres (16-bit), 0 = no patch", path.display())?;
    }
    if let (Some(path), Some(labels)) = (&args.labels, renderer.labels()) {
        let img = vservo::image::GrayImage::from_vec(
            w,
            h,
            labels.as_slice().iter().map(|&l| l.min(255) as u8).collect(),
        )?;
        write_gray(path, &img)?;
        crate::outln!("{}: labels (patch index + 1), 0 = no patch", path.display())?;
    }
    Ok(())
}

fn write_u16(path: &Path, w: usize, h: usize, data: Vec<u16>) -> CliResult<()> {
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w as u32, h as u32, data)
        .ok_or_else(|| CliError::Run(format!("{}: depth buffer of the wrong size", path.display())))?;
    buf.save(path).map_err(|e| CliError::Run(format!("{}: {e}", path.display())))
}

/// `render/256x256` and `render/640x480`: one frame of the two-patch scene, no noise.
pub fn bench_cases() -> Vec<BenchCase> {
    [(256u32, 256u32, 300.0), (640, 480, 600.0)]
        .into_iter()
        .map(|(w, h, focal)| {
            let scene = vservo::render::benchmark_scene().expect("the benchmark scene is valid");
            let cam = CameraIntrinsics::centred(focal, w, h).expect("valid camera");
            let mut renderer =
                Renderer::new(cam, RenderSettings { background: 128.0, ..RenderSettings::default() })
                    .expect("valid settings");
            let w_m_c = Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.02, 0.0));
            BenchCase::new(format!("render/{w}x{h}"), move || {
                renderer.render(&scene, &w_m_c, 0.0).expect("renders");
            })
        })
        .collect()
}
