"""Type stubs of the native module ``vservo._vservo`` (re-exported by ``vservo``)."""

from os import PathLike
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Image = Union[npt.NDArray[np.uint8], npt.NDArray[np.float32]]
_Mask = Union[npt.NDArray[np.bool_], npt.NDArray[np.uint8]]
_Vec = Union[npt.ArrayLike, Sequence[float]]
_Mat = npt.ArrayLike
_F64_1 = npt.NDArray[np.float64]
_F64_2 = npt.NDArray[np.float64]

def estimate_motion(
    image1: _Image,
    image2: _Image,
    model: str = "affine",
    mask: Optional[_Mask] = None,
    illumination: bool = False,
    levels: Optional[int] = None,
    origin: Optional[Tuple[float, float]] = None,
    cutoff_widening: bool = False,
) -> MotionResult:
    """The dominant 2-D parametric motion from ``image1`` to ``image2`` (robust
    multiresolution estimator, Odobez & Bouthemy 1995): a point at ``(u, v)`` (column, row)
    of image 1 moves to ``(u + dx, v + dy)`` in image 2.

    Images: 2-D C-contiguous ``uint8`` or ``float32`` arrays of the same shape and dtype,
    read in place. ``model``: ``"constant"`` (2 parameters), ``"affine"`` (6) or
    ``"quadratic"`` (8). ``mask``: support pixels (non-zero), same shape. ``illumination``:
    also estimate a global intensity offset ζ. ``levels``: pyramid levels (default 5).
    ``origin``: the model's origin in pixels (default: the support's centre of gravity).
    ``cutoff_widening``: widen each pixel's robust cut-off by its gradient times the last
    step while the steps shrink (fewer passes on whole photographs, as ``vservo motion``
    does; off by default, as in the library, for supports that another motion crosses).
    The GIL is released during the estimate.

    Raises ``TypeError`` (not an array, wrong dtype), ``ValueError`` (not 2-D, not
    C-contiguous, unknown model), ``SizeMismatchError``, ``InvalidParameterError`` and the
    ``MotionError`` family (too little support or texture, divergence)."""

def synthetic_pair(
    width: int, height: int, rotate_and_scale: bool = True
) -> Tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
    """The library's benchmark pair: a seeded band-limited texture and its exact warp by a
    small similarity (t = (1.5, -1) px, 0.01 rad, scale 1.01 about the centre) or by the
    translation alone, noise σ = 2, as uint8 ``(height, width)`` arrays."""

class MotionResult:
    """One motion estimate."""

    @property
    def model(self) -> str: ...
    @property
    def origin(self) -> Tuple[float, float]:
        """The origin ``(xc, yc)`` of the model's coordinates, pixels."""
    @property
    def params(self) -> _F64_1:
        """All eight parameters ``[c1, c2, a1, a2, a3, a4, q1, q2]`` (0 where the model has none)."""
    @property
    def parameters(self) -> Dict[str, float]:
        """The model's parameters by name."""
    @property
    def translation(self) -> Tuple[float, float]: ...
    @property
    def illumination(self) -> float:
        """ζ (gray levels): ``I2(p + w(p)) + ζ ≈ I1(p)``; 0 when not estimated."""
    @property
    def weights(self) -> npt.NDArray[np.float32]:
        """The final robust weights in [0, 1], one per pixel of image 1."""
    @property
    def support_share(self) -> float: ...
    @property
    def converged(self) -> bool: ...
    @property
    def conditioning(self) -> float: ...
    @property
    def gradient_energy(self) -> float: ...
    @property
    def scale(self) -> float: ...
    @property
    def passes(self) -> int: ...
    @property
    def levels(self) -> int: ...
    def displacement(self, u: float, v: float) -> Tuple[float, float]:
        """The displacement ``(dx, dy)`` of pixel ``(u, v)`` of image 1."""

class MotionEstimator:
    """The estimator kept over a sequence: buffers and pyramids reused; ``estimate_next``
    and ``estimate_against`` build one pyramid instead of two, ``estimate_again`` none. Pass
    the previous result as ``warm_start``."""

    def __init__(
        self,
        model: str = "affine",
        illumination: bool = False,
        levels: Optional[int] = None,
        origin: Optional[Tuple[float, float]] = None,
        cutoff_widening: bool = False,
    ) -> None: ...
    def estimate(
        self,
        image1: _Image,
        image2: _Image,
        mask: Optional[_Mask] = None,
        warm_start: Optional[MotionResult] = None,
    ) -> MotionResult: ...
    def estimate_next(
        self, image2: _Image, mask: Optional[_Mask] = None, warm_start: Optional[MotionResult] = None
    ) -> MotionResult:
        """The motion from the previous call's ``image2`` to this one."""
    def estimate_against(
        self, image2: _Image, mask: Optional[_Mask] = None, warm_start: Optional[MotionResult] = None
    ) -> MotionResult:
        """The motion from the previous call's ``image1`` to this ``image2`` (image 1's
        pyramid kept): one reference image against several others."""
    def estimate_again(
        self, mask: Optional[_Mask] = None, warm_start: Optional[MotionResult] = None
    ) -> MotionResult:
        """The motion between the previous call's two images again, over another ``mask``
        or from another start; no pyramid is built."""
    @property
    def model(self) -> str: ...
    @property
    def illumination(self) -> bool: ...
    @property
    def levels(self) -> int: ...
    @property
    def origin(self) -> Optional[Tuple[float, float]]: ...
    @property
    def cutoff_widening(self) -> bool: ...

def interaction_matrix(x: float, y: float, depth: float) -> _F64_2:
    """The 2×6 interaction matrix of the normalized image point ``(x, y)`` at depth ``Z``."""

class PanTiltHead:
    """A pan-tilt head: pan ``q1``, tilt ``q2``, ``L1`` from pan to tilt axis, the camera
    at ``(0, 0, L2)`` on the tilt axis."""

    def __init__(
        self,
        l1: float,
        l2: float,
        joint_limits: Optional[Tuple[_Vec, _Vec]] = None,
        rate_limits: Optional[_Vec] = None,
        q: Optional[_Vec] = None,
    ) -> None: ...
    q: _F64_1
    @property
    def l1(self) -> float: ...
    @property
    def mount_offset(self) -> _F64_1: ...
    def camera_pose(self, q: Optional[_Vec] = None) -> _F64_2:
        """``b_M_c`` (4×4) at ``q`` (default: the current joints)."""
    def camera_jacobian(self, q: Optional[_Vec] = None) -> _F64_2:
        """``c_J_q`` (6×2)."""
    def point_jacobian(self, x: float, y: float, depth: float, q: Optional[_Vec] = None) -> _F64_2:
        """``Lq = L(x, y, Z) c_J_q`` (2×2)."""
    def point_jacobian_inverse(self, x: float, y: float, depth: float, q: Optional[_Vec] = None) -> _F64_2:
        """``Lq⁻¹``; ``SingularError`` near the singularity."""
    def step(self, rates: _Vec, dt: float) -> _F64_1:
        """Applies joint rates for ``dt`` s after the limits; returns the rates applied."""

class FreeCamera:
    """A camera moved by a twist (ViSP's ``vpSimulatorCamera``)."""

    def __init__(self, pose: Optional[_Mat] = None, max_linear: float = 1.0, max_angular: float = ...) -> None: ...
    pose: _F64_2
    def camera_jacobian(self) -> _F64_2: ...
    def apply_twist(self, twist: _Vec, dt: float) -> _F64_1: ...

class ControlStep:
    """One step of the servo law."""

    command: _F64_1
    error: _F64_1
    error_norm: float
    rank: int
    gain: float
    singular_values: List[float]
    command_scale: float
    iteration: int

class ServoTask:
    """Image-based visual servoing on point features, for a free camera (``dof=6``) or a
    pan-tilt head (``dof=2``)."""

    def __init__(
        self,
        desired_points: _Mat,
        desired_depths: _Vec,
        interaction: str = "desired",
        gain: float = 0.5,
        adaptive_gain: Optional[Tuple[float, float, float]] = None,
        dof: int = 6,
        command_limits: Optional[_Vec] = None,
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    def set_features(self, points: _Mat, depths: _Vec) -> None: ...
    def error(self) -> _F64_1: ...
    def interaction_matrix(self) -> _F64_2: ...
    def compute_control(self, jacobian: _Mat) -> ControlStep: ...
    def step(self, robot: Union[FreeCamera, PanTiltHead], dt: float) -> ControlStep: ...

class ColoredNoiseAccelerationFilter:
    """Constant acceleration with coloured noise (Crétual & Chaumette 1998; ViSP's
    ``stateConstAccWithColoredNoise_MeasureVel``), state ``(v, ν, a)``."""

    def __init__(self, rho: float, dt: float, sigma_r2: float, sigma_q1_2: float, sigma_q2_2: float) -> None: ...
    def filter(self, measurement: float) -> float: ...
    def filter_many(self, measurements: _Vec) -> _F64_1: ...
    @property
    def predicted(self) -> float: ...
    @property
    def state(self) -> _F64_1: ...
    def reset(self) -> None: ...

class ColoredNoiseVelocityFilter:
    """Coloured noise on a constant signal, state ``(v, ν)``."""

    def __init__(self, rho: float, sigma_r2: float, sigma_q2: float) -> None: ...
    def filter(self, measurement: float) -> float: ...
    def filter_many(self, measurements: _Vec) -> _F64_1: ...
    @property
    def predicted(self) -> float: ...
    @property
    def state(self) -> _F64_1: ...
    def reset(self) -> None: ...

class DepthMotionEstimate:
    @property
    def depth(self) -> float: ...
    @property
    def depth_sigma(self) -> float: ...
    @property
    def depth_quality(self) -> str:
        """``"prior"``, ``"measured"`` or ``"held"``."""
    @property
    def position(self) -> Optional[_F64_1]: ...
    @property
    def motion(self) -> Optional[_F64_1]: ...
    @property
    def image_motion(self) -> _F64_1: ...
    @property
    def image_motion_covariance(self) -> _F64_2: ...
    @property
    def image_motion_source(self) -> str: ...

class DepthMotionEstimator:
    """Paper 000's distance and object-motion estimator (defaults: the triangle's).

    ``depth_sigma`` is calibrated only if ``image_sigma`` is the image point's real noise
    (normalized units): 0 means exact, simulated points.
    """

    def __init__(
        self,
        window: int = 20,
        image_sigma: float = 0.0,
        motion_jitter_sigma: float = 0.0,
        motion_change_sigma: float = 1e-3,
        depth_min: float = 0.5,
        depth_max: float = 100.0,
        prior_depth: float = 1.0,
        max_relative_range_sigma: float = 0.5,
        max_motion_sigma: float = 1.0,
        motion_jump_sigma: float = 0.1,
        image_motion: str = "fused",
        structure: str = "bearing_filter",
        hold_unobservable_depth: bool = False,
        overlap_inflation: bool = True,
        relinearize_run: bool = True,
    ) -> None: ...
    def update(self, camera_pose: _Mat, x: float, y: float) -> DepthMotionEstimate:
        """One frame: ``b_M_c`` (4×4) and the object's normalized image point."""
    @property
    def last(self) -> Optional[DepthMotionEstimate]: ...

class TrackUpdate:
    """What one ``Tracker.update`` found (position fields ``None`` unless tracking)."""

    @property
    def state(self) -> str:
        """``"detecting"``, ``"confirming"`` (a detected track not yet confirmed by its motion), ``"tracking"`` or ``"lost"``."""
    @property
    def loss_reason(self) -> Optional[str]: ...
    @property
    def loss_message(self) -> Optional[str]: ...
    @property
    def frame(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def started(self) -> bool: ...
    @property
    def centre(self) -> Optional[Tuple[float, float]]:
        """The object's centre ``(u, v)``, pixels."""
    @property
    def centre_normalized(self) -> Optional[Tuple[float, float]]: ...
    @property
    def motion_params(self) -> Optional[_F64_1]: ...
    @property
    def image_velocity(self) -> Optional[_F64_1]: ...
    @property
    def object_motion(self) -> Optional[_F64_1]: ...
    @property
    def object_motion_filtered(self) -> Optional[_F64_1]: ...
    @property
    def support_area(self) -> int: ...
    @property
    def support_share(self) -> Optional[float]: ...
    @property
    def mean_weight(self) -> Optional[float]: ...

class Tracker:
    """The image-motion tracker of a moving object (Crétual & Chaumette 1998): detection by
    differencing, robust motion over the support, centre integrated, motion filtered.
    Defaults: those of `vservo track` (regions from 50 px, the detected region refined, the
    support grown to the whole object; `growth=False` is the command's `--no-growth`)."""

    def __init__(
        self,
        focal_px: float,
        width: int,
        height: int,
        model: str = "affine",
        levels: int = 4,
        detection_threshold: float = 10.0,
        min_area: int = 50,
        filter: bool = True,
        initial_region: Optional[Tuple[int, int, int, int]] = None,
        growth: bool = True,
        region_refinement: bool = True,
    ) -> None: ...
    def update(
        self, image: npt.NDArray[np.uint8], time: float, camera_rotation: Tuple[float, float] = (0.0, 0.0)
    ) -> TrackUpdate: ...
    def track(
        self, frames: Union[npt.NDArray[np.uint8], Sequence[npt.NDArray[np.uint8]]], times: Optional[Sequence[float]] = None
    ) -> List[TrackUpdate]: ...
    @property
    def state(self) -> str: ...
    @property
    def centre(self) -> Optional[Tuple[float, float]]: ...
    @property
    def support(self) -> Optional[npt.NDArray[np.bool_]]: ...
    @property
    def weights(self) -> npt.NDArray[np.float32]: ...
    def restart(self) -> None: ...
    def start_at(self, u: int, v: int, width: int, height: int) -> None: ...

def scenario_text(name: str) -> str: ...
def builtin_scenarios() -> List[str]: ...
def _run_scenario(
    name_or_text: str, out_dir: Union[str, PathLike], seed: int = 1, quick: bool = False
) -> Tuple[str, List[str]]: ...
