//! `vservo synth-video`: a generated test video (Y4M) and its per-frame truth (CSV), for
//! testing trackers — ours and others — on footage whose answer is known.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use clap::Args;
use vservo_video::synthetic::{
    photo_surface, shared_data_dir, write_truth_csv, Photos, SceneVideo, SyntheticVideo, TruthRow, PRESETS,
    SCENE_PRESETS,
};
use vservo_video::{Y4mColour, Y4mWriter};

use crate::args::parse_size;
use crate::error::{CliError, CliResult};

/// Arguments of `vservo synth-video`.
#[derive(Debug, Args)]
#[command(after_help = "\
Presets: translate, turn-scale (±20° turn, ±15 % size), occluded (a still occluder hides 35 % of \
the object for the middle third), ramp (+15 gray levels over the run), jump (60 px at the middle \
frame), photo (a photograph on the square over grass: ../shared/data/coffee.png and grass.png, or \
$VSERVO_DATA, when present; else a generated texture with flat regions).
Scene presets (a walker: a torso with swinging legs and arms; the torso is the target), over \
grass.png with astronaut.png on the torso, coffee.png on the second walker and brick.png on the \
post when the shared data folder is there, else generated textures: walker (stands still from 35 % \
to 50 % of the run; 360 frames), crossing (a second walker crosses in front mid-run; 300), post (a \
still post at 84 % of the width, where the eptz view is at its pan limit; the walker passes behind \
it, leaves by the right edge and comes back; 360), enter (enters from the left edge, leaves by it, \
comes back; 360). Their truth adds in_sight, in_image_share, standing and the second walker's \
outline (d_*). The truth file's '#' lines say which texture was used and every parameter of the \
scene.")]
pub struct SynthVideoArgs {
    /// The preset.
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(
        PRESETS.iter().map(|p| p.0).chain(SCENE_PRESETS.iter().map(|p| p.0))
    ))]
    pub preset: String,
    /// Output directory: `video.y4m` (8-bit mono) and `truth.csv` are written there.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of frames (default: 100; the scene presets' own, 300 or 360).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Image size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Seed of the textures and the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The photograph for the `photo` preset (default: coffee.png in the shared data folder).
    #[arg(long)]
    pub photo: Option<PathBuf>,
}

/// Runs `vservo synth-video`.
pub fn run(args: &SynthVideoArgs) -> CliResult<()> {
    if let Some(n) = args.frames.filter(|&n| n < 2) {
        return Err(CliError::Input(format!("--frames: {n} is fewer than 2")));
    }
    let (width, height) = args.size;
    let data = shared_data_dir();
    if SCENE_PRESETS.iter().any(|p| p.0 == args.preset) {
        let photos = match &data {
            Some(d) => Photos::from_dir(d).map_err(|e| CliError::input(d, e))?,
            None => Photos::default(),
        };
        let video = SceneVideo::preset(&args.preset, width, height, args.frames, args.seed, &photos)
            .map_err(|e| CliError::Input(e.to_string()))?;
        return write_outputs(args, video.fps, &video.describe(), |w| video.write_y4m(w));
    }
    let (photo, grass) = if args.preset == "photo" {
        let photo_path = args.photo.clone().or_else(|| data.as_ref().map(|d| d.join("coffee.png")));
        let photo = match photo_path {
            Some(p) if p.is_file() => Some(photo_surface(&p).map_err(|e| CliError::input(&p, e))?),
            Some(p) if args.photo.is_some() => return Err(CliError::input(&p, "no such file")),
            _ => None,
        };
        let grass = match data.as_ref().map(|d| d.join("grass.png")) {
            Some(p) if p.is_file() => Some(photo_surface(&p).map_err(|e| CliError::input(&p, e))?),
            _ => None,
        };
        (photo, grass)
    } else {
        (None, None)
    };
    let frames = args.frames.unwrap_or(100);
    let video = SyntheticVideo::preset(&args.preset, width, height, frames, args.seed, photo, grass)
        .map_err(|e| CliError::Input(e.to_string()))?;
    write_outputs(args, video.fps, &video.describe(), |w| video.write_y4m(w))
}

type Writer = Y4mWriter<BufWriter<std::fs::File>>;

/// Writes `video.y4m` through `render` and `truth.csv` with `comments`.
fn write_outputs(
    args: &SynthVideoArgs,
    fps: f64,
    comments: &[String],
    render: impl FnOnce(&mut Writer) -> vservo_video::Result<Vec<TruthRow>>,
) -> CliResult<()> {
    let (width, height) = args.size;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::io(&args.out, e))?;
    let video_path = args.out.join("video.y4m");
    let file = std::fs::File::create(&video_path).map_err(|e| CliError::io(&video_path, e))?;
    let mut writer = Y4mWriter::new(BufWriter::new(file), width, height, fps, Y4mColour::Mono)
        .map_err(|e| CliError::Run(e.to_string()))?;
    let started = std::time::Instant::now();
    let truth = render(&mut writer).map_err(|e| CliError::Run(format!("{}: {e}", video_path.display())))?;
    writer.finish().map_err(|e| CliError::Run(format!("{}: {e}", video_path.display())))?;
    let truth_path = args.out.join("truth.csv");
    let mut out =
        BufWriter::new(std::fs::File::create(&truth_path).map_err(|e| CliError::io(&truth_path, e))?);
    write_truth_csv(&mut out, comments, &truth).map_err(|e| CliError::io(&truth_path, e))?;
    out.flush().map_err(|e| CliError::io(&truth_path, e))?;
    eprintln!(
        "synth-video {}: {} frames {width}x{height} in {:.2} s",
        args.preset,
        truth.len(),
        started.elapsed().as_secs_f64()
    );
    crate::outln!("{}", video_path.display())?;
    crate::outln!("{}", truth_path.display())?;
    Ok(())
}
