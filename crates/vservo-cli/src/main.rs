//! `vservo`: visual servoing experiments, reports, and motion estimation on image files.

use clap::{CommandFactory, Parser, Subcommand};
use vservo_cli::error::{CliError, CliResult};
use vservo_cli::{cmd, scenario};

/// Visual servoing from one camera: the experiments of Firouzi & Najjaran (2010) and
/// Crétual & Chaumette (1998), and the tools they are made of.
#[derive(Debug, Parser)]
#[command(name = "vservo", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run built-in scenarios (all of them by default) or a scenario file, and write a report.
    Run(cmd::run::RunArgs),
    /// List the built-in scenarios.
    List,
    /// Print a built-in scenario's file, every parameter with its unit.
    Show {
        /// The scenario's name (see `vservo list`).
        name: String,
    },
    /// Run the built-in benchmarks (rendering, pyramids, motion estimation, control loops).
    Bench(cmd::bench::BenchArgs),
    /// Render the image a camera at a pose takes of a scene file (textured planes).
    Render(cmd::render::RenderArgs),
    /// Estimate the dominant 2-D parametric motion between two images (robust, multiresolution).
    Motion(cmd::motion::MotionArgs),
    /// Write a generated test video (Y4M) with its per-frame truth (CSV): a textured square
    /// moving over a textured plane, from a preset.
    SynthVideo(cmd::synth_video::SynthVideoArgs),
    /// Follow a moving object in a video (still camera): its centre, support and motion, frame by frame.
    Track(cmd::track::TrackArgs),
    /// Score a tracker's CSV (frame,x,y,state) against a generated video's truth: frames on
    /// the target, false `tracking` frames, frames to get back on it, centre error.
    Score(cmd::score::ScoreArgs),
    /// Drive a pan-tilt camera (VISCA over IP, VISCA or Pelco-D over serial or TCP), or run
    /// a camera emulator: `vservo ptz URL status|home|goto|drive|stop`, `vservo ptz emulate`.
    Ptz(cmd::ptz::PtzArgs),
    /// Steer a virtual pan-tilt camera onto a moving object in a video from a still camera:
    /// the view as a video, its pan, tilt and homography per frame, and a summary.
    Eptz(cmd::eptz::EptzArgs),
    /// Follow a moving object with a pan-tilt camera: the tracker on its live video, the
    /// velocity law turning its head (VISCA or Pelco-D), the head's angles per frame.
    Follow(cmd::follow::FollowArgs),
    /// Print a shell completion script.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

fn dispatch(cli: Cli) -> CliResult<()> {
    match cli.command {
        Command::Run(args) => cmd::run::run(&args),
        Command::List => {
            for b in scenario::BUILTINS {
                vservo_cli::outln!("{:<22} {}", b.name, b.description)?;
            }
            Ok(())
        }
        Command::Show { name } => match scenario::builtin(&name) {
            Some(b) => {
                vservo_cli::out!("{}", b.toml)?;
                Ok(())
            }
            None => Err(CliError::Input(format!("no built-in scenario `{name}` (see `vservo list`)"))),
        },
        Command::Bench(args) => cmd::bench::run(&args),
        Command::Render(args) => cmd::render::run(&args),
        Command::Motion(args) => cmd::motion::run(&args),
        Command::SynthVideo(args) => cmd::synth_video::run(&args),
        Command::Track(args) => cmd::track::run(&args),
        Command::Score(args) => cmd::score::run(&args),
        Command::Ptz(args) => cmd::ptz::run(&args),
        Command::Eptz(args) => cmd::eptz::run(&args),
        Command::Follow(args) => cmd::follow::run(&args),
        Command::Completions { shell } => {
            // Generated into memory: clap_complete panics on a closed pipe.
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "vservo", &mut script);
            vservo_cli::out!("{}", String::from_utf8_lossy(&script))
        }
    }
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = dispatch(cli) {
        if matches!(e, CliError::StdoutClosed) {
            return;
        }
        eprintln!("vservo: {e}");
        std::process::exit(e.exit_code());
    }
}
