//! [`PtzHead`]: a real (or emulated) pan-tilt camera behind the same [`Robot<2>`] trait as the
//! simulated [`PanTiltHead`], with a watchdog.
//!
//! `step` quantizes the joint rates to the camera's speed steps through its speed table, sends
//! the drive command, then reads the position back: `joint_positions` are the camera's
//! measured angles, and [`PtzHead::measured_rotation`] gives the joint motion since the last
//! call (what the tracker needs as the camera's own rotation). The kinematics (camera pose,
//! Jacobian) are those of the given [`PanTiltHead`], with the camera's limits.
//!
//! Angle conventions: the cameras count pan positive to the right and tilt positive up;
//! [`PanTiltHead`] turns `q1` about the base `z` axis (up), so positive `q1` looks to the left.
//! Hence `q1 = −pan`, `q2 = tilt`, in radians.
//!
//! Safety: a watchdog thread sends stop when no command has come for the watchdog timeout
//! while the head moves (a stalled loop); every failure of `step` sends stop before returning
//! the error; dropping the head stops it.

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, SMatrix, SVector, Vector2};
use vservo::robot::{rate_scale, PanTiltHead, Robot, StepReport};

use crate::device::{LinkStats, PanTiltDevice};
use crate::error::{PtzError, Result};

struct Shared {
    device: Mutex<Box<dyn PanTiltDevice>>,
    last_command: Mutex<Instant>,
    moving: AtomicBool,
    shutdown: AtomicBool,
    watchdog_stops: AtomicU32,
}

fn lock<T: ?Sized>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic elsewhere must not stop us from sending stop.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A pan-tilt camera as a [`Robot<2>`].
pub struct PtzHead {
    shared: Arc<Shared>,
    kinematics: PanTiltHead,
    name: String,
    q: Vector2<f64>,
    q_at_last_rotation: Vector2<f64>,
    /// Half a position unit a joint, radians: how near a limit counts as at it.
    limit_tolerance: Vector2<f64>,
    watchdog: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for PtzHead {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PtzHead").field("device", &self.name).field("q", &self.q).finish()
    }
}

impl PtzHead {
    /// A head on `device`, with the kinematics `kinematics` (its joint and rate limits are
    /// replaced by the camera's), a watchdog of timeout `watchdog`, and its position read.
    pub fn new(device: Box<dyn PanTiltDevice>, kinematics: PanTiltHead, watchdog: Duration) -> Result<Self> {
        let table = device.table().clone();
        let rad = |d: f64| d.to_radians();
        // q1 = −pan: the pan limits swap.
        let min = Vector2::new(rad(-table.pan.max_degrees), rad(table.tilt.min_degrees));
        let max = Vector2::new(rad(-table.pan.min_degrees), rad(table.tilt.max_degrees));
        let limits = Vector2::new(rad(table.pan.max_speed()), rad(table.tilt.max_speed()));
        let kinematics = kinematics
            .with_joint_limits(min, max)
            .and_then(|k| k.with_rate_limits(limits))
            .map_err(|e| PtzError::Invalid { what: "head kinematics", detail: e.to_string() })?;
        let name = device.device().to_string();
        let shared = Arc::new(Shared {
            device: Mutex::new(device),
            last_command: Mutex::new(Instant::now()),
            moving: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
            watchdog_stops: AtomicU32::new(0),
        });
        let thread_shared = Arc::clone(&shared);
        let period = (watchdog / 4).max(Duration::from_millis(5));
        let watchdog_thread = std::thread::Builder::new()
            .name("ptz-watchdog".into())
            .spawn(move || {
                while !thread_shared.shutdown.load(Ordering::SeqCst) {
                    std::thread::sleep(period);
                    let idle = lock(&thread_shared.last_command).elapsed();
                    if thread_shared.moving.load(Ordering::SeqCst) && idle > watchdog {
                        // Counted before the stop is sent: the stop itself may fail (the
                        // camera is gone); it is retried on the next period while moving.
                        let stopped = lock(&thread_shared.device).stop().is_ok();
                        if stopped {
                            thread_shared.moving.store(false, Ordering::SeqCst);
                            thread_shared.watchdog_stops.fetch_add(1, Ordering::SeqCst);
                        }
                    }
                }
            })
            .map_err(|e| PtzError::Io {
                device: name.clone(),
                what: "starting the watchdog thread",
                source: e,
            })?;
        let limit_tolerance = Vector2::new(
            rad(0.5 / table.pan.units_per_degree.abs()),
            rad(0.5 / table.tilt.units_per_degree.abs()),
        );
        let mut head = PtzHead {
            shared,
            kinematics,
            name,
            q: Vector2::zeros(),
            q_at_last_rotation: Vector2::zeros(),
            limit_tolerance,
            watchdog: Some(watchdog_thread),
        };
        head.refresh()?;
        head.q_at_last_rotation = head.q;
        Ok(head)
    }

    /// Opens the camera a URL names (see [`CameraUrl`](crate::CameraUrl)) as a head: the
    /// form a scenario option `head = "URL"` needs.
    pub fn open(url: &str, kinematics: PanTiltHead, watchdog: Duration) -> Result<Self> {
        let url = crate::url::CameraUrl::parse(url)?;
        Self::new(crate::device::connect(&url)?, kinematics, watchdog)
    }

    /// The device's URL.
    pub fn device_name(&self) -> &str {
        &self.name
    }

    /// The kinematics, with the camera's limits.
    pub fn kinematics(&self) -> &PanTiltHead {
        &self.kinematics
    }

    /// Reads the position from the camera.
    pub fn refresh(&mut self) -> Result<Vector2<f64>> {
        let (pan, tilt) = lock(&self.shared.device).position()?;
        self.q = Vector2::new(-pan.to_radians(), tilt.to_radians());
        let _ = self.kinematics.set_joint_positions(self.q.zip_zip_map(
            &self.kinematics.joint_limits().0,
            &self.kinematics.joint_limits().1,
            |q, lo, hi| q.clamp(lo, hi),
        ));
        Ok(self.q)
    }

    /// Turns the camera to the joints `q` (radians, the kinematics' convention) with an
    /// absolute position command, waits at most `wait` until it is there, and reads the
    /// position back: how a run puts the head at its initial joints.
    pub fn goto_joints(&mut self, q: Vector2<f64>, wait: Duration) -> Result<Vector2<f64>> {
        *lock(&self.shared.last_command) = Instant::now();
        {
            let mut device = lock(&self.shared.device);
            // q1 = −pan.
            device.goto(-q[0].to_degrees(), q[1].to_degrees(), wait)?;
            self.shared.moving.store(false, Ordering::SeqCst);
        }
        let q = self.refresh()?;
        self.q_at_last_rotation = q;
        Ok(q)
    }

    /// A failure of the robot interface: stop attempted, the error names the device.
    fn failed(&mut self, e: PtzError) -> vservo::Error {
        let stop = match self.stop() {
            Ok(()) => "stop sent".to_string(),
            Err(s) => format!("stop attempted, failed: {s}"),
        };
        vservo::Error::Device { device: self.name.clone(), detail: format!("{e}; {stop}") }
    }

    /// The joint motion `Δq` measured (from position replies) since the last call, radians.
    pub fn measured_rotation(&mut self) -> Vector2<f64> {
        let dq = self.q - self.q_at_last_rotation;
        self.q_at_last_rotation = self.q;
        dq
    }

    /// Stops the head.
    pub fn stop(&mut self) -> Result<()> {
        lock(&self.shared.device).stop()?;
        self.shared.moving.store(false, Ordering::SeqCst);
        Ok(())
    }

    /// How many times the watchdog has stopped the head.
    pub fn watchdog_stops(&self) -> u32 {
        self.shared.watchdog_stops.load(Ordering::SeqCst)
    }

    /// What the link has seen.
    pub fn link_stats(&self) -> LinkStats {
        lock(&self.shared.device).stats()
    }

    /// One command: quantize, drive, read back. Errors after stop was attempted.
    fn try_step(&mut self, joint_rates: &SVector<f64, 2>) -> Result<StepReport<2>> {
        let scale = rate_scale(joint_rates, &self.kinematics.rate_limits());
        let wanted = joint_rates * scale;
        let table = lock(&self.shared.device).table().clone();
        // q1 = −pan.
        let pan = table.pan.quantize(-wanted[0].to_degrees());
        let tilt = table.tilt.quantize(wanted[1].to_degrees());
        let (lo, hi) = self.kinematics.joint_limits();
        let mut at_limit = [false; 2];
        let mut applied =
            Vector2::new(-pan.degrees_per_second.to_radians(), tilt.degrees_per_second.to_radians());
        for i in 0..2 {
            let tol = self.limit_tolerance[i];
            let pushing_out = (self.q[i] <= lo[i] + tol && applied[i] < 0.0)
                || (self.q[i] >= hi[i] - tol && applied[i] > 0.0);
            if pushing_out {
                at_limit[i] = true;
                applied[i] = 0.0;
            }
        }
        *lock(&self.shared.last_command) = Instant::now();
        {
            let mut device = lock(&self.shared.device);
            let pan = if at_limit[0] { table.pan.quantize(0.0) } else { pan };
            let tilt = if at_limit[1] { table.tilt.quantize(0.0) } else { tilt };
            self.shared.moving.store(pan.direction != 0 || tilt.direction != 0, Ordering::SeqCst);
            device.drive(pan, tilt)?;
        }
        self.refresh()?;
        // The camera stops itself at its limits: an axis found there, still pushed out, is
        // reported stopped by its limit.
        for i in 0..2 {
            let tol = self.limit_tolerance[i];
            if (self.q[i] <= lo[i] + tol && applied[i] < 0.0)
                || (self.q[i] >= hi[i] - tol && applied[i] > 0.0)
            {
                at_limit[i] = true;
                applied[i] = 0.0;
            }
        }
        Ok(StepReport { applied, rate_scale: scale, at_position_limit: at_limit })
    }
}

impl Robot<2> for PtzHead {
    fn joint_positions(&self) -> SVector<f64, 2> {
        self.q
    }
    fn camera_pose(&self) -> Isometry3<f64> {
        self.kinematics.camera_pose_at(&self.q)
    }
    fn camera_jacobian(&self) -> SMatrix<f64, 6, 2> {
        self.kinematics.camera_jacobian_at(&self.q)
    }
    /// Sends the quantized rates now (a real head runs in real time: `dt` is checked but the
    /// motion is what the camera did, read back from it).
    fn step(&mut self, joint_rates: &SVector<f64, 2>, dt: f64) -> vservo::Result<StepReport<2>> {
        if !dt.is_finite() || dt < 0.0 {
            return Err(vservo::Error::InvalidParameter {
                name: "dt",
                value: dt,
                allowed: "a finite dt >= 0",
            });
        }
        for (i, name) in ["pan rate", "tilt rate"].iter().enumerate() {
            if !joint_rates[i].is_finite() {
                return Err(vservo::Error::InvalidParameter {
                    name,
                    value: joint_rates[i],
                    allowed: "a finite number",
                });
            }
        }
        self.try_step(joint_rates).map_err(|e| self.failed(e))
    }
    /// Asks the camera where it is (a position inquiry): the joints of the moment, as a loop
    /// in real time needs them. A failure is an error after a stop was attempted.
    fn sense(&mut self) -> vservo::Result<SVector<f64, 2>> {
        self.refresh().map_err(|e| self.failed(e))
    }
}

impl Drop for PtzHead {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        if let Some(t) = self.watchdog.take() {
            let _ = t.join();
        }
        // Fail safe: whatever happened, the head does not keep moving after us.
        let _ = lock(&self.shared.device).stop();
    }
}
