//! Following a moving object with a pan-tilt head: the [`Tracker`] on the head's camera
//! frames, and the velocity law of Crétual & Chaumette (paper 001) turning the head
//! ([`HeadFollower`]); the law's step shared with the electronic pan-tilt loop
//! ([`law_rotation`]).
//!
//! ```text
//! at frame k (time t_k), head angles q_k measured at that time:
//!   ŵ_k = J_ω(q_k) (q_k - q_{k-1}) / (t_k - t_{k-1})   the camera's measured rotation (ωx, ωy),
//!                                                   J_ω rows 4-5 of the camera Jacobian c_J_q
//!   tracker on I_k with ŵ_k:  s, ∂ŝ/∂t (Kalman-filtered ṡ - L(s) ŵ)
//!   ω = -λ L⁻¹(s) s - L⁻¹(s) ∂ŝ/∂t                    (VelocityTrackingLaw), 0 unless tracking
//!   q̇ = J_ω(q_k)⁻¹ ω,  sent to the head (which saturates and quantizes it)
//! ```
//!
//! The head is still while the tracker detects (differencing needs a still camera).

use nalgebra::{Matrix2, Vector2};

use crate::camera::{CameraIntrinsics, NormalizedPoint};
use crate::control::image_motion::VelocityTrackingLaw;
use crate::error::{finite, positive, Error, Result};
use crate::image::GrayImage;
use crate::lens::{CalibratedCamera, LensDistortion};
use crate::robot::Robot;
use crate::tracking::{TrackState, TrackUpdate, Tracker, TrackerConfig};

/// The rotation `(ωx, ωy)` (rad/s, camera frame) the velocity law commands for one tracker
/// update: `-λ L⁻¹(s) s - L⁻¹(s) ∂ŝ/∂t` with the tracker's filtered object motion, zero
/// unless the tracker is tracking (the camera holds still while it detects).
///
/// `to_camera` carries the tracker's centre (normalized) into the frame of the camera the
/// rotation turns, with the Jacobian of that map (to carry `∂ŝ/∂t`): the identity for a head
/// whose own camera is tracked, the virtual view's for an electronic pan-tilt camera; `None`
/// (the point is behind that camera) commands nothing.
pub fn law_rotation<F>(law: &VelocityTrackingLaw, track: &TrackUpdate, to_camera: F) -> Result<Vector2<f64>>
where
    F: FnOnce(NormalizedPoint) -> Option<(NormalizedPoint, Matrix2<f64>)>,
{
    if track.state != TrackState::Tracking {
        return Ok(Vector2::zeros());
    }
    let Some(s_tracked) = track.centre_normalized else { return Ok(Vector2::zeros()) };
    let Some((s, j)) = to_camera(s_tracked) else { return Ok(Vector2::zeros()) };
    let motion = j * track.object_motion_filtered.unwrap_or_else(Vector2::zeros);
    law.command_compensated(Vector2::new(s.x, s.y), motion)
}

/// What the camera's view does at a frame, beside the tracker's state: a loop whose camera
/// has a reach (a head's joint limits, a virtual view's pan and tilt limits) says when the
/// object is beyond it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewState {
    /// The tracker has no object (detecting or lost): the view holds still.
    Holding,
    /// The view follows the tracked object.
    Following,
    /// The object is beyond the view's reach: the view waits at its limit, still pushed
    /// towards the object, until the object comes back within reach.
    AtLimit,
}

impl ViewState {
    /// `holding`, `following` or `at_limit`.
    pub fn name(&self) -> &'static str {
        match self {
            ViewState::Holding => "holding",
            ViewState::Following => "following",
            ViewState::AtLimit => "at_limit",
        }
    }

    /// The state a CSV's state column gives: `at_limit` while the view waits at its limit,
    /// else the tracker's (`detecting`, `tracking`, `lost`).
    pub fn column<'a>(&self, track: &'a TrackState) -> &'a str {
        match self {
            ViewState::AtLimit => "at_limit",
            _ => track.name(),
        }
    }
}

/// The options of a [`HeadFollower`].
#[derive(Debug, Clone, PartialEq)]
pub struct HeadFollowerConfig {
    /// The head camera's intrinsics (the frames' size).
    pub camera: CameraIntrinsics,
    /// The tracker.
    pub tracker: TrackerConfig,
    /// Gain `λ` (1/s) of the velocity law.
    pub lambda: f64,
    /// How long each command is held (s): the frame period, passed to the head's `step` (a
    /// simulated head integrates the command over it; a real one moves in real time).
    pub period: f64,
}

/// What one [`HeadFollower::update`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadFollowerUpdate {
    /// The tracker's result on the frame (with a lens, its centre, normalized centre and
    /// velocities undistorted).
    pub track: TrackUpdate,
    /// The head's joint positions at the frame (as measured), radians.
    pub joint_positions: Vector2<f64>,
    /// The camera's measured rotation `ŵ = (ωx, ωy)` (rad/s) over the interval since the
    /// previous frame, from the head's joints (zero at the first frame).
    pub measured_rotation: Vector2<f64>,
    /// The rotation `(ωx, ωy)` (rad/s) the law commands for the next interval.
    pub rotation: Vector2<f64>,
    /// The joint rates `q̇ = J_ω⁻¹ ω` sent to the head, rad/s.
    pub joint_rates: Vector2<f64>,
    /// The joint rates the head reports it applied (after saturation and, for a real
    /// camera, its speed steps), rad/s.
    pub applied: Vector2<f64>,
    /// What the head did: [`ViewState::AtLimit`] when the law pushed a joint into its
    /// position limit (the object is off centre beyond it, out of the head's reach).
    pub view_state: ViewState,
}

/// The paper's loop on a head: a [`Tracker`] on the frames of the camera the head turns, the
/// velocity law on its output, the head's measured motion as the camera rotation both use
/// (see the module's equations). Any [`Robot<2>`] whose camera Jacobian's rotation rows
/// `(ωx, ωy)` are invertible (a pan-tilt head away from tilt ±90°).
///
/// ```
/// use nalgebra::Vector2;
/// use vservo::camera::CameraIntrinsics;
/// use vservo::follow::{HeadFollower, HeadFollowerConfig};
/// use vservo::robot::PanTiltHead;
/// use vservo::tracking::TrackerConfig;
/// use vservo::image::GrayImage;
/// let camera = CameraIntrinsics::centred(200.0, 64, 48)?;
/// let config = HeadFollowerConfig { camera, tracker: TrackerConfig::default(), lambda: 2.0, period: 0.04 };
/// let mut follower = HeadFollower::new(config)?;
/// let mut head = PanTiltHead::new(0.0, 0.0)?;
/// // Nothing moves: the tracker detects nothing and the head holds still.
/// for k in 0..3 {
///     let u = follower.update(&mut head, &GrayImage::filled(64, 48, 100), k as f64 * 0.04)?;
///     assert_eq!(u.joint_rates, Vector2::zeros());
/// }
/// # Ok::<(), vservo::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct HeadFollower {
    tracker: Tracker,
    law: VelocityTrackingLaw,
    period: f64,
    last: Option<(Vector2<f64>, f64)>,
    /// The camera's lens, when it distorts.
    lens: Option<CalibratedCamera>,
}

impl HeadFollower {
    /// The loop. Refuses a bad tracker or gain.
    pub fn new(config: HeadFollowerConfig) -> Result<Self> {
        let tracker = Tracker::new(config.camera, config.tracker)?;
        let law = VelocityTrackingLaw::new(positive("lambda", config.lambda)?, None)?;
        let period = positive("command period", config.period)?;
        Ok(Self { tracker, law, period, last: None, lens: None })
    }

    /// The loop for a head camera whose lens distorts (`config.camera` its `K`): the
    /// tracker works on the frames' pixels with `K`, and its centre and velocities are
    /// undistorted ([`CalibratedCamera::undistort_track_update`]) before the law, which
    /// works in undistorted normalized coordinates. (The tracker removes the head's
    /// measured rotation, `L(s) ŵ`, in its own, distorted, coordinates: exact on the axis,
    /// to first order in the distortion elsewhere.)
    pub fn with_lens(config: HeadFollowerConfig, distortion: LensDistortion) -> Result<Self> {
        let camera = config.camera;
        let mut out = Self::new(config)?;
        out.lens = (distortion != LensDistortion::None).then(|| CalibratedCamera::new(camera, distortion));
        Ok(out)
    }

    /// The tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// One frame (time stamps increasing): `head`'s joint positions must be its angles at the
    /// frame's time (a real camera reads them first); tracks with the measured rotation,
    /// commands the law's rotation as joint rates (held until the next frame). Errors for
    /// bad input, a singular head Jacobian, or a head that refuses the command (a real one
    /// stops itself first).
    pub fn update<R: Robot<2>>(
        &mut self,
        head: &mut R,
        frame: &GrayImage,
        time: f64,
    ) -> Result<HeadFollowerUpdate> {
        finite("time stamp", time)?;
        let q = head.joint_positions();
        let jw = rotation_jacobian(head);
        let measured = match self.last {
            Some((q0, t0)) => {
                if time <= t0 {
                    return Err(Error::InvalidParameter {
                        name: "time stamp",
                        value: time,
                        allowed: "later than the previous frame's",
                    });
                }
                jw * (q - q0) / (time - t0)
            }
            None => Vector2::zeros(),
        };
        let mut track = self.tracker.update(frame, time, measured)?;
        self.last = Some((q, time));
        if let Some(camera) = &self.lens {
            let support = self.tracker.support().map(|m| (m, 1.0));
            camera.undistort_track_update_over(&mut track, support).map_err(|e| Error::OutOfView {
                detail: format!("the tracked centre at frame time {time} s: {e}"),
            })?;
        }
        let rotation = law_rotation(&self.law, &track, |s| Some((s, Matrix2::identity())))?;
        let joint_rates = if rotation == Vector2::zeros() {
            Vector2::zeros()
        } else {
            let inverse = jw.try_inverse().filter(|_| jw.determinant().abs() > 1e-6).ok_or_else(|| {
                Error::Singular {
                    what: "head rotation Jacobian J_ω (rows ωx, ωy of c_J_q)",
                    detail: format!("determinant {:e} at joints ({}, {})", jw.determinant(), q.x, q.y),
                }
            })?;
            inverse * rotation
        };
        let report = head.step(&joint_rates, self.period)?;
        let view_state = match (&track.state, report.at_position_limit.iter().any(|&b| b)) {
            (TrackState::Tracking, true) => ViewState::AtLimit,
            (TrackState::Tracking, false) => ViewState::Following,
            _ => ViewState::Holding,
        };
        Ok(HeadFollowerUpdate {
            track,
            joint_positions: q,
            measured_rotation: measured,
            rotation,
            joint_rates,
            applied: report.applied,
            view_state,
        })
    }
}

/// Rows `ωx, ωy` of the head's camera Jacobian: `(ωx, ωy) = J_ω q̇`.
fn rotation_jacobian<R: Robot<2>>(head: &R) -> Matrix2<f64> {
    let j = head.camera_jacobian();
    Matrix2::new(j[(3, 0)], j[(3, 1)], j[(4, 0)], j[(4, 1)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PanTiltHead;

    #[test]
    fn the_rotation_jacobian_of_the_head_is_its_omega_rows() {
        // ω = (q̇2, -c2 q̇1, s2 q̇1) in the camera frame.
        let mut head = PanTiltHead::new(0.0, 0.0).unwrap();
        head.set_joint_positions(Vector2::new(0.3, 0.2)).unwrap();
        let j = rotation_jacobian(&head);
        assert!((j - Matrix2::new(0.0, 1.0, -(0.2f64).cos(), 0.0)).abs().max() < 1e-12, "{j}");
    }
}
