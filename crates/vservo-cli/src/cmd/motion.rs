//! `vservo motion IMAGE1 IMAGE2`: the dominant 2-D parametric motion between two image
//! files (robust multiresolution estimator, SPEC section 7), and the benchmark cases of
//! the estimator for `vservo bench`.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, ValueEnum};
use vservo::image::GrayImage;
use vservo::motion::{
    MotionConfig, MotionEstimate, MotionEstimator, MotionModelKind, Pyramid, DEFAULT_LEVELS,
};

use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};
use crate::imageio::{read_gray, write_gray};

/// The model to estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// Translation (2 parameters).
    Constant,
    /// Affine (6 parameters).
    Affine,
    /// Quadratic, the motion of a plane (8 parameters).
    Quadratic,
}

impl From<ModelArg> for MotionModelKind {
    fn from(m: ModelArg) -> Self {
        match m {
            ModelArg::Constant => MotionModelKind::Constant,
            ModelArg::Affine => MotionModelKind::Affine,
            ModelArg::Quadratic => MotionModelKind::Quadratic,
        }
    }
}

/// Arguments of `vservo motion`.
#[derive(Debug, Args)]
pub struct MotionArgs {
    /// First image (PNG, JPEG, PGM/PPM; colour is converted to gray).
    pub image1: PathBuf,
    /// Second image, same size.
    pub image2: PathBuf,
    /// Parametric model.
    #[arg(long, value_enum, default_value_t = ModelArg::Affine)]
    pub model: ModelArg,
    /// Estimate a global intensity offset between the images too.
    #[arg(long)]
    pub illumination: bool,
    /// Support mask (same size; non-zero pixels are used).
    #[arg(long, value_name = "MASK.png")]
    pub mask: Option<PathBuf>,
    /// Pyramid levels (default 5: translations up to about 48 px converge).
    #[arg(long, default_value_t = DEFAULT_LEVELS as u32, value_parser = clap::value_parser!(u32).range(1..=16))]
    pub levels: u32,
    /// Origin of the model's coordinates, pixels (default: the support's centre of gravity).
    #[arg(long, value_name = "X,Y", value_parser = parse_origin)]
    pub origin: Option<[f64; 2]>,
    /// Write the final weight map (0-255 for weights 0-1) to this PNG.
    #[arg(long, value_name = "OUT.png")]
    pub weights: Option<PathBuf>,
    /// Run the estimate N times and report its timing (both pyramids included, decoding not).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub repeat: u64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Leave the interpolation bias in the estimate (no correction of the bias of bilinear
    /// interpolation, `MotionConfig::interpolation_bias_correction`), for comparisons.
    #[arg(long)]
    pub no_bias_correction: bool,
    /// Keep Tukey's cut-off the same for every pixel while the motion is still unknown (no
    /// widening by the gradient times the last increment,
    /// `MotionConfig::cutoff_widening`, on here, off in the library's defaults).
    #[arg(long)]
    pub no_cutoff_widening: bool,
}

fn parse_origin(s: &str) -> Result<[f64; 2], String> {
    let (x, y) = s.split_once(',').ok_or_else(|| format!("`{s}`: expected X,Y"))?;
    let parse = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("`{t}` is not a finite number"))
    };
    Ok([parse(x)?, parse(y)?])
}

/// Runs `vservo motion`.
pub fn run(args: &MotionArgs) -> CliResult<()> {
    let i1 = read_gray(&args.image1)?;
    let i2 = read_gray(&args.image2)?;
    if i1.dimensions() != i2.dimensions() {
        return Err(CliError::input(
            &args.image2,
            format!(
                "size {}x{} differs from the first image's {}x{}",
                i2.width(),
                i2.height(),
                i1.width(),
                i1.height()
            ),
        ));
    }
    if i1.width() < 8 || i1.height() < 8 {
        return Err(CliError::input(&args.image1, "images must be at least 8x8 pixels"));
    }
    let mask = match &args.mask {
        Some(path) => {
            let m = read_gray(path)?;
            if m.dimensions() != i1.dimensions() {
                return Err(CliError::input(
                    path,
                    format!(
                        "mask size {}x{} differs from the images' {}x{}",
                        m.width(),
                        m.height(),
                        i1.width(),
                        i1.height()
                    ),
                ));
            }
            Some(m)
        }
        None => None,
    };
    let config = MotionConfig {
        model: args.model.into(),
        illumination: args.illumination,
        levels: args.levels as usize,
        origin: args.origin,
        interpolation_bias_correction: !args.no_bias_correction,
        cutoff_widening: !args.no_cutoff_widening,
        ..MotionConfig::default()
    };
    let mut estimator = MotionEstimator::new(config).map_err(|e| CliError::Input(e.to_string()))?;
    let mut times = Vec::with_capacity(args.repeat as usize);
    let mut result: Option<MotionEstimate> = None;
    for _ in 0..args.repeat {
        let t = Instant::now();
        let r = estimator.estimate(&i1, &i2, mask.as_ref(), None)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        result = Some(r);
    }
    let r = result.ok_or_else(|| CliError::Run("no estimate was run".into()))?;
    times.sort_by(f64::total_cmp);
    let median = if times.len() % 2 == 1 {
        times[times.len() / 2]
    } else {
        0.5 * (times[times.len() / 2 - 1] + times[times.len() / 2])
    };
    if let Some(path) = &args.weights {
        let w = estimator.weights();
        let img = GrayImage::from_fn(w.width(), w.height(), |u, v| {
            (w.at(u, v) * 255.0).round().clamp(0.0, 255.0) as u8
        });
        write_gray(path, &img)?;
    }
    let m = r.model();
    let p = m.params();
    if args.json {
        let names = ["c1", "c2", "a1", "a2", "a3", "a4", "q1", "q2"];
        let params: serde_json::Map<String, serde_json::Value> =
            names.iter().zip(p).map(|(n, v)| (n.to_string(), serde_json::json!(v))).collect();
        let out = serde_json::json!({
            "model": m.kind().name(),
            "origin": m.origin(),
            "params": params,
            "illumination": r.illumination(),
            "support_share": r.support_share(),
            "converged": r.converged(),
            "conditioning": r.conditioning(),
            "bias_correction": !args.no_bias_correction,
            "cutoff_widening": !args.no_cutoff_widening,
            "passes": r.passes(),
            "passes_per_level": (0..r.levels()).map(|l| r.passes_at_level(l)).collect::<Vec<_>>(),
            "time_ms": { "median": median, "min": times[0] },
        });
        crate::outln!("{}", serde_json::to_string_pretty(&out).map_err(|e| CliError::Run(e.to_string()))?)?;
    } else {
        let o = m.origin();
        crate::outln!("model          {} about ({:.2}, {:.2})", m.kind().name(), o[0], o[1])?;
        crate::outln!("translation    c1 = {:+.5}  c2 = {:+.5} px", p[0], p[1])?;
        if m.kind() != MotionModelKind::Constant {
            crate::outln!(
                "affine         a1 = {:+.6}  a2 = {:+.6}  a3 = {:+.6}  a4 = {:+.6}",
                p[2],
                p[3],
                p[4],
                p[5]
            )?;
        }
        if m.kind() == MotionModelKind::Quadratic {
            crate::outln!("quadratic      q1 = {:+.4e}  q2 = {:+.4e}", p[6], p[7])?;
        }
        if args.illumination {
            crate::outln!("illumination   ζ = {:+.3} gray levels", r.illumination())?;
        }
        crate::outln!(
            "support share  {:.3}   conditioning {:.3}   converged {}   ({} passes, {} levels)",
            r.support_share(),
            r.conditioning(),
            r.converged(),
            r.passes(),
            r.levels()
        )?;
        let per_level: Vec<String> = (0..r.levels()).map(|l| r.passes_at_level(l).to_string()).collect();
        crate::outln!("passes/level   {} (level 0 = full resolution first)", per_level.join(" "))?;
        crate::outln!("time           median {median:.3} ms, min {:.3} ms ({} runs)", times[0], times.len())?;
    }
    Ok(())
}

const SIZES: [(usize, usize); 3] = [(256, 256), (640, 480), (1920, 1080)];

/// The photos of the shared data folder that `vservo bench` warps (those present).
pub const BENCH_PHOTOS: [&str; 5] =
    ["astronaut.png", "brick.png", "coffee.png", "grass.png", "hubble_deep_field.jpg"];
/// Sizes of the photo pairs: a 256x256 crop at the photo's scale, and 640x480.
pub const PHOTO_SIZES: [(usize, usize); 2] = [(256, 256), (640, 480)];

/// The known affine motion of the photo pairs (`vservo::motion::synthetic::photo_motion`).
pub use vservo::motion::synthetic::photo_motion;
/// A pair of images of a photograph under [`photo_motion`]
/// (`vservo::motion::synthetic::photo_pair`, which `scripts/peers/ecc.py` mirrors).
pub use vservo::motion::synthetic::photo_pair;

/// Bench cases: `pyramid/{size}` (one pyramid, default levels),
/// `motion/{constant,affine,quadratic}/{size}` (one estimate, both pyramids included) on the
/// generated pair, `motion/photo-affine/{photo}/{size}` on the photo pairs of
/// [`photo_pair`] (skipped, with a note on stderr, when the shared data folder is absent),
/// and each motion case again as `motion-uncorrected/…` without the interpolation-bias
/// correction (what the correction costs, in the same run). Every motion case widens the
/// cut-offs (`MotionConfig::cutoff_widening`), as `vservo motion` does on whole images.
pub fn bench_cases() -> Vec<BenchCase> {
    let mut cases = generated_bench_cases();
    cases.extend(photo_bench_cases());
    cases
}

/// The cases on generated images: `pyramid/…`, `motion/…` and `motion-uncorrected/…`.
fn generated_bench_cases() -> Vec<BenchCase> {
    let mut cases = Vec::new();
    for &(w, h) in &SIZES {
        let (i1, i2) = vservo::motion::synthetic::similarity_pair(w, h, true);
        let (t1, t2) = vservo::motion::synthetic::similarity_pair(w, h, false);
        let image = i1.clone();
        let mut pyramid = Pyramid::new();
        cases.push(BenchCase::new(format!("pyramid/{w}x{h}"), move || {
            pyramid.build(&image, DEFAULT_LEVELS).expect("pyramid of a generated image");
        }));
        for kind in [MotionModelKind::Constant, MotionModelKind::Affine, MotionModelKind::Quadratic] {
            for correction in [true, false] {
                // The constant model on a pure translation, the others on the similarity.
                let (a, b) = if kind == MotionModelKind::Constant {
                    (t1.clone(), t2.clone())
                } else {
                    (i1.clone(), i2.clone())
                };
                let config = MotionConfig {
                    interpolation_bias_correction: correction,
                    cutoff_widening: true,
                    ..MotionConfig::new(kind)
                };
                let mut est = MotionEstimator::new(config).expect("default configuration");
                let group = if correction { "motion" } else { "motion-uncorrected" };
                cases.push(BenchCase::new(format!("{group}/{}/{w}x{h}", kind.name()), move || {
                    let _ = std::hint::black_box(est.estimate(&a, &b, None, None));
                }));
            }
        }
    }
    cases
}

/// `motion/photo-affine/{photo}/{size}` and their `motion-uncorrected` twins: the pairs are
/// made at the first sample (in the warm-up, not timed).
fn photo_bench_cases() -> Vec<BenchCase> {
    let Some(dir) = vservo_video::synthetic::shared_data_dir() else {
        eprintln!("vservo: note: shared data folder (../shared/data or $VSERVO_DATA) not found, motion/photo-affine cases skipped");
        return Vec::new();
    };
    let mut cases = Vec::new();
    for name in BENCH_PHOTOS {
        let path = dir.join(name);
        if !path.is_file() {
            eprintln!("vservo: note: {} not found, its motion/photo-affine cases skipped", path.display());
            continue;
        }
        let stem = name.split('.').next().unwrap_or(name).to_string();
        for &(w, h) in &PHOTO_SIZES {
            for correction in [true, false] {
                let config = MotionConfig {
                    interpolation_bias_correction: correction,
                    cutoff_widening: true,
                    ..MotionConfig::new(MotionModelKind::Affine)
                };
                let mut est = MotionEstimator::new(config).expect("default configuration");
                let group = if correction { "motion" } else { "motion-uncorrected" };
                let path = path.clone();
                let mut pair: Option<(GrayImage, GrayImage)> = None;
                cases.push(BenchCase::new(format!("{group}/photo-affine/{stem}/{w}x{h}"), move || {
                    if pair.is_none() {
                        match read_gray(&path) {
                            Ok(photo) => pair = Some(photo_pair(&photo, w, h)),
                            Err(e) => {
                                eprintln!("vservo: note: {}: {e}", path.display());
                                pair = Some((GrayImage::new(w, h), GrayImage::new(w, h)));
                            }
                        }
                    }
                    if let Some((a, b)) = &pair {
                        let _ = std::hint::black_box(est.estimate(a, b, None, None));
                    }
                }));
            }
        }
    }
    cases
}

/// The pyramid cases alone (the `pyramid` group of `vservo bench`).
pub fn pyramid_bench_cases() -> Vec<BenchCase> {
    generated_bench_cases().into_iter().filter(|c| c.name.starts_with("pyramid/")).collect()
}

/// The estimation cases alone (the `motion` group of `vservo bench`, with the
/// `motion-uncorrected` twins).
pub fn motion_bench_cases() -> Vec<BenchCase> {
    bench_cases().into_iter().filter(|c| c.name.starts_with("motion")).collect()
}
