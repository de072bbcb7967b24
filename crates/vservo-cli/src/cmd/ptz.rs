//! `vservo ptz`: drive a pan-tilt camera (VISCA over IP, VISCA or Pelco-D over serial or TCP),
//! and `vservo ptz emulate`: a camera emulator on loopback.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::{Args, Parser, Subcommand, ValueEnum};
use vservo::render::RenderSettings;
use vservo_ptz::{
    connect, CameraUrl, EmulatedProtocol, Emulator, EmulatorConfig, Faults, PanTiltDevice, SceneCamera,
    SpeedTable, StreamConfig,
};

use crate::error::{CliError, CliResult};
use crate::interrupt::{watch_ctrl_c, INTERRUPTED};
use crate::scene_file::load_scene;

/// Arguments of `vservo ptz`.
#[derive(Debug, Args)]
#[command(after_help = "\
Drive a camera:  vservo ptz URL status | home | goto PAN TILT | drive PAN_RATE TILT_RATE [--for S] | stop

URLs: visca-udp://HOST:PORT (VISCA over IP, port 52381 by default on cameras), \
visca-tcp://HOST:PORT, visca-serial:///dev/ttyUSB0?baud=9600, pelco-d-tcp://HOST:PORT?address=1, \
pelco-d-serial:///dev/ttyUSB0?baud=2400&address=1. Options: address, baud, table (a speed table \
name or TOML file), timeout_ms (each attempt, default 300), attempts (default 4).

Angles in degrees in the camera's convention: pan positive to the right, tilt positive up. \
Rates in degrees a second, quantized to the camera's speed steps through its speed table. \
`drive` stops the head when it ends, on Ctrl-C and on any error.")]
pub struct PtzArgs {
    /// `emulate`, or a camera URL followed by its action.
    #[command(subcommand)]
    pub command: PtzCommand,
}

/// The `vservo ptz` forms.
#[derive(Debug, Subcommand)]
pub enum PtzCommand {
    /// Run a camera emulator (loopback unless --bind says otherwise) until Ctrl-C or --for.
    Emulate(Box<EmulateArgs>),
    /// A camera URL and its action (see below).
    #[command(external_subcommand)]
    Camera(Vec<String>),
}

/// The protocol an emulator speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EmulatedArg {
    /// VISCA over IP (UDP).
    Visca,
    /// Plain VISCA over TCP.
    ViscaTcp,
    /// Pelco-D over TCP.
    PelcoD,
}

/// Arguments of `vservo ptz emulate`.
#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// The protocol.
    #[arg(value_enum)]
    pub protocol: EmulatedArg,
    /// The port (0: any free port; the address is printed on the first line).
    #[arg(long)]
    pub port: u16,
    /// The address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// The camera model: a built-in speed table's name or a TOML file.
    #[arg(long)]
    pub speed_table: Option<String>,
    /// The camera's address (VISCA 1-7, Pelco-D 1-255).
    #[arg(long, default_value_t = 1)]
    pub address: u8,
    /// Probability in [0, 1] of dropping each message, both ways.
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Send every reply this many milliseconds late.
    #[arg(long, default_value_t = 0)]
    pub delay_ms: u64,
    /// Answer every N-th command with an error.
    #[arg(long)]
    pub error_every: Option<u32>,
    /// Go silent after this many seconds.
    #[arg(long)]
    pub silent_after: Option<f64>,
    /// Seed of the fault injector.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop the head when no message has come for this many milliseconds.
    #[arg(long)]
    pub watchdog_ms: Option<u64>,
    /// Acceleration limit of the emulated axes, degrees/s².
    #[arg(long, default_value_t = 500.0)]
    pub acceleration: f64,
    /// Stop after this many seconds (default: run until Ctrl-C); with --video, --frames or
    /// --seconds bound the run instead.
    #[arg(long = "for")]
    pub duration: Option<f64>,
    /// Be a camera too: render what the head sees of this scene file (the `vservo render`
    /// format; the camera at the identity pose is the head at pan 0, tilt 0).
    #[arg(long, requires = "video")]
    pub scene: Option<PathBuf>,
    /// Where the camera's mono YUV4MPEG2 stream goes: `-` (stdout), a file or a named pipe.
    #[arg(long, requires = "scene")]
    pub video: Option<String>,
    /// Frames a second of the video.
    #[arg(long, default_value_t = 25.0)]
    pub fps: f64,
    /// End the video after this many frames (then the emulator ends once its client is idle).
    #[arg(long)]
    pub frames: Option<usize>,
    /// End the video after this many seconds.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Gaussian sensor noise of the video, gray levels.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Give up when the video's reader has taken no frame for this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub write_timeout: f64,
}

/// `vservo ptz URL ...`, parsed after the URL.
#[derive(Debug, Parser)]
#[command(name = "vservo ptz", no_binary_name = false)]
struct CameraArgs {
    /// The camera URL.
    url: String,
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// Print the pan and tilt angles (degrees) and the speed table.
    Status,
    /// Go to pan 0, tilt 0.
    Home {
        /// Longest wait for the camera to arrive, seconds.
        #[arg(long, default_value_t = 15.0)]
        wait: f64,
    },
    /// Go to PAN TILT (degrees).
    Goto {
        /// Pan, degrees (positive right).
        #[arg(allow_hyphen_values = true)]
        pan: f64,
        /// Tilt, degrees (positive up).
        #[arg(allow_hyphen_values = true)]
        tilt: f64,
        /// Longest wait for the camera to arrive, seconds.
        #[arg(long, default_value_t = 15.0)]
        wait: f64,
    },
    /// Move at PAN_RATE TILT_RATE (degrees a second), then stop.
    Drive {
        /// Pan rate, degrees a second (positive right).
        #[arg(allow_hyphen_values = true)]
        pan_rate: f64,
        /// Tilt rate, degrees a second (positive up).
        #[arg(allow_hyphen_values = true)]
        tilt_rate: f64,
        /// How long, seconds.
        #[arg(long = "for", default_value_t = 1.0)]
        duration: f64,
    },
    /// Stop both axes.
    Stop,
}

fn seconds(name: &str, value: f64, max: f64) -> CliResult<Duration> {
    if value.is_finite() && value >= 0.0 && value <= max {
        Ok(Duration::from_secs_f64(value))
    } else {
        Err(CliError::Input(format!("{name} = {value}: expected seconds in [0, {max}]")))
    }
}

/// Runs `vservo ptz`.
pub fn run(args: &PtzArgs) -> CliResult<()> {
    match &args.command {
        PtzCommand::Emulate(e) => emulate(e),
        PtzCommand::Camera(words) => {
            let parsed = CameraArgs::try_parse_from(
                std::iter::once("vservo ptz".to_string()).chain(words.iter().cloned()),
            )
            .map_err(|e| CliError::Input(e.to_string()))?;
            camera(&parsed)
        }
    }
}

/// Stops the camera when dropped: on every way out of `drive`, errors and panics included.
struct StopOnDrop(Box<dyn PanTiltDevice>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        let _ = self.0.stop();
    }
}

fn print_status(cam: &mut dyn PanTiltDevice) -> CliResult<()> {
    let (pan, tilt) = cam.position().map_err(|e| CliError::Run(e.to_string()))?;
    crate::outln!("pan {pan:.3}° tilt {tilt:.3}° (table {})", cam.table().name)?;
    Ok(())
}

fn camera(args: &CameraArgs) -> CliResult<()> {
    let url = CameraUrl::parse(&args.url).map_err(|e| CliError::Input(e.to_string()))?;
    if let Action::Goto { pan, tilt, .. } | Action::Drive { pan_rate: pan, tilt_rate: tilt, .. } =
        &args.action
    {
        if !pan.is_finite() || !tilt.is_finite() {
            return Err(CliError::Input(format!("{pan}, {tilt}: expected finite numbers")));
        }
    }
    let run_err = |e: vservo_ptz::PtzError| CliError::Run(e.to_string());
    let mut cam = connect(&url).map_err(|e| match e {
        vservo_ptz::PtzError::SpeedTable { .. } | vservo_ptz::PtzError::Url { .. } => {
            CliError::Input(e.to_string())
        }
        other => CliError::Run(other.to_string()),
    })?;
    match &args.action {
        Action::Status => print_status(cam.as_mut()),
        Action::Stop => {
            cam.stop().map_err(run_err)?;
            crate::outln!("stopped")?;
            Ok(())
        }
        Action::Home { wait } => {
            cam.home(seconds("--wait", *wait, 600.0)?).map_err(run_err)?;
            print_status(cam.as_mut())
        }
        Action::Goto { pan, tilt, wait } => {
            cam.goto(*pan, *tilt, seconds("--wait", *wait, 600.0)?).map_err(run_err)?;
            print_status(cam.as_mut())
        }
        Action::Drive { pan_rate, tilt_rate, duration } => {
            let duration = seconds("--for", *duration, 3600.0)?;
            watch_ctrl_c();
            let table = cam.table().clone();
            let (pan, tilt) = (table.pan.quantize(*pan_rate), table.tilt.quantize(*tilt_rate));
            // A notice: a closed standard output must not keep the camera from driving.
            let _ = crate::outln!(
                "driving pan {:.3}°/s (step {:#04x}), tilt {:.3}°/s (step {:#04x}) for {:.2} s",
                pan.degrees_per_second,
                pan.step,
                tilt.degrees_per_second,
                tilt.step,
                duration.as_secs_f64()
            );
            let mut guard = StopOnDrop(cam);
            let start = Instant::now();
            // Resent every 100 ms: a camera with a communication-loss stop keeps moving only
            // while commands come.
            while start.elapsed() < duration {
                if INTERRUPTED.load(Ordering::SeqCst) {
                    guard.0.stop().map_err(run_err)?;
                    return Err(CliError::Run("interrupted; the camera was stopped".into()));
                }
                guard.0.drive(pan, tilt).map_err(|e| {
                    let stop = match guard.0.stop() {
                        Ok(()) => "stop sent".to_string(),
                        Err(s) => format!("stop attempted, failed: {s}"),
                    };
                    CliError::Run(format!("{e}; {stop}"))
                })?;
                std::thread::sleep(Duration::from_millis(100).min(duration.saturating_sub(start.elapsed())));
            }
            guard.0.stop().map_err(run_err)?;
            print_status(guard.0.as_mut())
        }
    }
}

fn emulate(args: &EmulateArgs) -> CliResult<()> {
    let protocol = match args.protocol {
        EmulatedArg::Visca => EmulatedProtocol::ViscaUdp,
        EmulatedArg::ViscaTcp => EmulatedProtocol::ViscaTcp,
        EmulatedArg::PelcoD => EmulatedProtocol::PelcoTcp,
    };
    let table_protocol = if args.protocol == EmulatedArg::PelcoD {
        vservo_ptz::speed::TableProtocol::PelcoD
    } else {
        vservo_ptz::speed::TableProtocol::Visca
    };
    let table = match &args.speed_table {
        Some(t) => SpeedTable::load(t).map_err(|e| CliError::Input(e.to_string()))?,
        None => SpeedTable::default_for(table_protocol),
    };
    if table.protocol != table_protocol {
        return Err(CliError::Input(format!("speed table {} is not for this protocol", table.name)));
    }
    if !(0.0..=1.0).contains(&args.drop) {
        return Err(CliError::Input(format!("--drop {}: expected a probability in [0, 1]", args.drop)));
    }
    if args.protocol != EmulatedArg::PelcoD && !(1..=7).contains(&args.address) {
        return Err(CliError::Input(format!("--address {}: VISCA addresses are 1-7", args.address)));
    }
    if !(args.acceleration.is_finite() && args.acceleration > 0.0) {
        return Err(CliError::Input(format!(
            "--acceleration {}: expected a positive number",
            args.acceleration
        )));
    }
    let silent_after = args.silent_after.map(|s| seconds("--silent-after", s, 86_400.0)).transpose()?;
    let duration = args.duration.map(|s| seconds("--for", s, 86_400.0)).transpose()?;
    let mut config = EmulatorConfig::new(protocol, table);
    config.bind = SocketAddr::new(args.bind, args.port);
    config.address = args.address;
    config.acceleration = args.acceleration;
    config.watchdog = args.watchdog_ms.map(Duration::from_millis);
    config.faults = Faults {
        drop: args.drop,
        delay: Duration::from_millis(args.delay_ms),
        error_every: args.error_every,
        silent_after,
        seed: args.seed,
    };
    let table_name = config.table.name.clone();
    let mut camera = match &args.scene {
        Some(path) => Some(scene_camera(path, args.noise)?),
        None => None,
    };
    let stream = match &args.video {
        Some(_) => {
            let mut stream = StreamConfig::new(args.fps);
            if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 1000.0) {
                return Err(CliError::Input(format!(
                    "--fps {}: expected 0 to 1000 frames a second",
                    args.fps
                )));
            }
            stream.frames = args.frames;
            stream.duration = args.seconds.map(|s| seconds("--seconds", s, 86_400.0)).transpose()?;
            stream.write_timeout = seconds("--write-timeout", args.write_timeout, 3600.0)?;
            Some(stream)
        }
        None => None,
    };
    let emulator = Emulator::start(config)
        .map_err(|e| CliError::Run(format!("starting the emulator on {}:{}: {e}", args.bind, args.port)))?;
    // With the video on stdout, what the emulator says goes to stderr.
    let to_stderr = args.video.as_deref() == Some("-");
    let say = |line: String| {
        if to_stderr {
            eprintln!("{line}");
        } else {
            // The emulator serves on whether or not anyone reads what it says.
            let _ = crate::outln!("{line}");
        }
    };
    say(format!("listening on {} ({:?}, table {table_name})", emulator.local_addr(), protocol));
    watch_ctrl_c();
    let start = Instant::now();
    let mut result = Ok(());
    if let (Some(camera), Some(stream), Some(video)) = (&mut camera, &stream, &args.video) {
        let output = video_output(video);
        match vservo_ptz::stream_video(&emulator, camera, output, stream, &INTERRUPTED) {
            Ok(r) => say(format!(
                "video: {} frames at {} frames/s to {video}; {} late (by up to {:.1} ms)",
                r.frames,
                args.fps,
                r.late_frames,
                1e3 * r.max_lateness
            )),
            Err(e) => result = Err(CliError::Run(format!("{video}: {e}"))),
        }
        if video == "-" {
            // The reader sees the end of the video now, not when this process exits: it
            // can still stop the head while the emulator serves it below.
            release_stdout();
        }
        // The client stops the head once the video ends: serve it until it is idle (1 s
        // without a message), at most 10 s.
        let linger = Instant::now();
        while !INTERRUPTED.load(Ordering::SeqCst)
            && linger.elapsed() < Duration::from_secs(10)
            && emulator.since_last_message() < Duration::from_secs(1)
            && !emulator.is_finished()
        {
            std::thread::sleep(Duration::from_millis(20));
        }
    } else {
        while !INTERRUPTED.load(Ordering::SeqCst)
            && duration.is_none_or(|d| start.elapsed() < d)
            && !emulator.is_finished()
        {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let s = emulator.state();
    say(format!(
        "pan {:.3}° tilt {:.3}°, moving {:.3}°/s {:.3}°/s; {} messages, {} dropped, {} error replies, {} watchdog stops",
        s.pan, s.tilt, s.pan_velocity, s.tilt_velocity, s.messages, s.dropped, s.errors_sent, s.watchdog_stops
    ));
    emulator.shutdown();
    result
}

/// The emulator's camera from a scene file.
fn scene_camera(path: &std::path::Path, noise: f64) -> CliResult<SceneCamera> {
    if !(noise.is_finite() && (0.0..=100.0).contains(&noise)) {
        return Err(CliError::Input(format!("--noise {noise}: expected gray levels in [0, 100]")));
    }
    let loaded = load_scene(path)?;
    let settings =
        RenderSettings { background: loaded.background, noise_sigma: noise, ..RenderSettings::default() };
    SceneCamera::new(loaded.scene, loaded.intrinsics, settings).map_err(|e| CliError::input(path, e))
}

/// Points the process's stdout at /dev/null, closing the pipe it was (the writer's own copy
/// is closed by then).
fn release_stdout() {
    #[cfg(unix)]
    if let Ok(null) = std::fs::OpenOptions::new().write(true).open("/dev/null") {
        let _ = nix::unistd::dup2_stdout(&null);
    }
}

/// Opens the video output on the writer's thread: stdout unbuffered (a frame goes out
/// whole, at once), or a file or named pipe (opening a pipe waits for its reader).
fn video_output(video: &str) -> impl FnOnce() -> std::io::Result<std::fs::File> + Send + 'static {
    let video = video.to_string();
    move || {
        if video == "-" {
            use std::os::fd::AsFd;
            Ok(std::fs::File::from(std::io::stdout().as_fd().try_clone_to_owned()?))
        } else {
            std::fs::OpenOptions::new().write(true).create(true).truncate(true).open(&video)
        }
    }
}
