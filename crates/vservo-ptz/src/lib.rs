//! Pan-tilt cameras for vservo: VISCA (over IP, serial, TCP) and Pelco-D, behind the same
//! [`vservo::robot::Robot`] trait as the simulated head, and a camera emulator on loopback.
//!
//! - [`visca`], [`visca_ip`], [`pelco`]: the codecs, pure and byte-exact;
//! - [`speed`]: per-model speed tables (degrees a second per step, position units);
//! - [`transport`], [`url`], [`device`]: links, camera URLs, protocol clients with bounded
//!   waits and retries;
//! - [`head`]: [`head::PtzHead`], a `Robot<2>` with a watchdog;
//! - [`emulator`]: a camera that answers as the protocols do, with injected faults;
//! - [`camera_view`]: the emulator as a camera, rendering a scene from its head's angles as
//!   a YUV4MPEG2 stream.
//!
//! A head over VISCA over IP, here against the emulator on loopback (a real camera: its URL):
//!
//! ```
//! use std::time::Duration;
//! use nalgebra::Vector2;
//! use vservo::robot::{PanTiltHead, Robot};
//! use vservo_ptz::{EmulatedProtocol, Emulator, EmulatorConfig, PtzHead, SpeedTable};
//!
//! let camera = Emulator::start(EmulatorConfig::new(EmulatedProtocol::ViscaUdp, SpeedTable::load("sony-evi-d100")?))?;
//! let url = format!("visca-udp://{}", camera.local_addr());
//! let mut head = PtzHead::open(&url, PanTiltHead::new(0.0, 0.0)?, Duration::from_millis(500))?;
//! // 0.1 rad/s = 5.7°/s of pan to the left becomes the EVI-D100's nearest step, 6.1°/s.
//! let report = head.step(&Vector2::new(0.1, 0.0), 0.04)?;
//! assert!((report.applied[0] - 6.1_f64.to_radians()).abs() < 1e-12);
//! let dq = head.measured_rotation(); // joint motion read back from the camera
//! # let _ = dq;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ```
//! use vservo_ptz::visca::Command;
//! // Pan-tiltDrive Stop for the camera at address 1 (Sony EVI-D100 command list).
//! assert_eq!(Command::stop().encode(1).unwrap(), [0x81, 0x01, 0x06, 0x01, 0x01, 0x01, 0x03, 0x03, 0xFF]);
//! ```

pub mod camera_view;
pub mod device;
pub mod emulator;
pub mod error;
pub mod head;
pub mod pelco;
pub mod speed;
pub mod transport;
pub mod url;
pub mod visca;
pub mod visca_ip;

pub use camera_view::{stream_video, SceneCamera, StreamConfig, StreamReport};
pub use device::{connect, LinkStats, PanTiltDevice};
pub use emulator::{EmulatedProtocol, Emulator, EmulatorConfig, EmulatorState, Faults};
pub use error::{CodecError, PtzError, Result};
pub use head::PtzHead;
pub use speed::SpeedTable;
pub use url::CameraUrl;
