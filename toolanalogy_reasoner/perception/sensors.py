"""Sensor models: what a depth camera and the Panda's joint torque sensors report.

The simulator renders exact depth and exact actuator torques. A real robot gets neither, so
with realistic sensing (the default of ``toolanalogy select`` and of the benchmark, see
:class:`Sensing`) both pass through the models below before the reasoner sees them. Every
random draw comes from an explicit ``numpy.random.Generator``.

Depth: a structured-light camera (Kinect v1 class), :class:`DepthNoise`.

* Axial noise, Nguyen, Izadi & Lovell (2012), "Modeling Kinect sensor noise for improved 3D
  reconstruction and tracking" (3DIMPVT), fitted over 0.5-3 m:
  ``sigma_z(z, theta) = 0.0012 + 0.0019 (z - 0.4)^2`` [m] for incidence angles up to 60 deg,
  plus ``0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2`` beyond. ``z`` is the depth [m],
  ``theta`` the angle between the surface normal and the camera ray. The close-up camera
  of :mod:`~toolanalogy_reasoner.perception.observe` sees surfaces from about 0.3 m, where
  the fit is extrapolated (about 1.2 mm); the Kinect's near mode starts at 0.4 m.
* Lateral noise, same paper: ``sigma_L = 0.8 + 0.035 theta / (pi/2 - theta)`` pixels of its
  640 x 480 depth image (focal length 585 px), i.e. ``sigma_L z / 585`` metres, applied as a
  random displacement of the pixel each depth is read from (so edges fray, as they do).
* Projector shadow: the pattern is projected from 7.5 cm beside the camera (the Kinect's
  baseline, Khoshelham & Oude Elberink 2012, Sensors 12(2)). Surface the projector cannot
  light, beside every near edge, returns no depth. It is computed exactly from the true depth
  image along the image rows (the epipolar lines of a rectified pair).
* Edge dropout: a pixel whose matching window straddles a depth step larger than one native
  pixel of disparity (``585 px * 0.075 m * |1/z1 - 1/z2| > 1``) is ambiguous; such pixels and
  their neighbours out to ``edge_band`` pixels are dropped with probability ``edge_dropout``.
  The band (2 px here, the half-width of a 9 x 9 native window at half resolution) follows the
  Kinect's matching window; the probability (0.5) is a round choice, not a measured figure.
* Grazing returns: beyond ``max_incidence`` (80 deg) the pattern is too stretched to match and
  the pixel returns nothing (a round choice; Nguyen et al. measured up to about 70-80 deg).

Joint torques: the Franka Emika Panda, :class:`TorqueNoise`. White noise of ``white`` = 0.03
N m per joint and sample (a few 0.01 N m, the order of the Panda's joint torque resolution in
Franka's data sheet, quoted from memory: below 0.02 N m) plus a bias per joint, drawn once per
lift with standard deviation ``bias`` = 0.05 N m, standing in for the offset and dynamic-model
error left after calibration (a round figure of that order, not from a data sheet; published
identifications of the Panda's dynamics, e.g. Gaz et al. 2019 (RA-L 4(4)), leave residual
torques of the order of 0.1 N m on the large joints, before any payload tare).

None of these parameters was tuned on any object: they are the figures above, fixed before the
models were first run.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["IDEAL", "REALISTIC", "DepthNoise", "Sensing", "TorqueNoise"]


@dataclasses.dataclass(frozen=True)
class DepthNoise:
    """Structured-light depth noise (module docstring; Nguyen et al. 2012 for the noise).

    Attributes:
        axial_base: Constant term of the axial standard deviation [m].
        axial_quadratic: Quadratic coefficient [m / m^2] of the axial standard deviation.
        axial_centre: Depth [m] around which the quadratic term is centred.
        axial_angle: Coefficient [m^1.5] of the incidence term (beyond ``angle_onset``).
        angle_onset: Incidence angle [rad] beyond which the incidence term applies.
        lateral_px: Lateral standard deviation [native px] at normal incidence.
        lateral_angle_px: Coefficient [native px] of its incidence term.
        native_focal: Focal length [px] of the sensor's native depth image (640 x 480).
        baseline: Projector-camera baseline [m], along the image's x axis (projector right).
        edge_band: Half-width [px of the rendered image] of the dropout band at a depth step.
        edge_dropout: Probability that a pixel in that band returns no depth.
        max_incidence: Incidence angle [rad] beyond which a pixel returns no depth.
    """

    axial_base: float = 0.0012
    axial_quadratic: float = 0.0019
    axial_centre: float = 0.4
    axial_angle: float = 0.0001
    angle_onset: float = np.radians(60.0)
    lateral_px: float = 0.8
    lateral_angle_px: float = 0.035
    native_focal: float = 585.0
    baseline: float = 0.075
    edge_band: int = 2
    edge_dropout: float = 0.5
    max_incidence: float = np.radians(80.0)

    def axial_sigma(self, z: np.ndarray, theta: np.ndarray | float = 0.0) -> np.ndarray:
        """Axial standard deviation [m] at depth ``z`` [m] and incidence ``theta`` [rad]."""
        z = np.asarray(z, dtype=float)
        theta = np.minimum(np.asarray(theta, dtype=float), self.max_incidence)
        sigma = self.axial_base + self.axial_quadratic * (z - self.axial_centre) ** 2
        steep = theta > self.angle_onset
        extra = self.axial_angle / np.sqrt(np.maximum(z, 1e-3)) * theta**2 / (
            np.pi / 2 - theta) ** 2
        return sigma + np.where(steep, extra, 0.0)

    def lateral_sigma_px(self, theta: np.ndarray, focal: float) -> np.ndarray:
        """Lateral standard deviation [px of an image with focal length ``focal``]."""
        theta = np.minimum(np.asarray(theta, dtype=float), self.max_incidence)
        native = self.lateral_px + self.lateral_angle_px * theta / (np.pi / 2 - theta)
        return native * focal / self.native_focal

    def apply(self, depth: np.ndarray, focal: float, rng: np.random.Generator,
              *, valid: np.ndarray | None = None) -> np.ndarray:
        """The depth image (h, w) [m] the sensor reports for a true one; 0 = no return.

        Args:
            depth: True depth along the optical axis (h, w) [m].
            focal: Focal length [px] of this image (square pixels, centred principal point).
            rng: The generator every draw comes from.
            valid: Pixels (h, w) that see a surface (default: finite and > 0).

        Returns:
            The noisy depth (h, w) [m], 0 where the sensor returns nothing.
        """
        z = np.asarray(depth, dtype=float)
        ok = np.isfinite(z) & (z > 0) if valid is None else np.asarray(valid, bool) & (z > 0)
        theta = incidence(z, focal, ok)
        drop = ~ok | (theta > self.max_incidence)
        drop |= projector_shadow(z, ok, focal * self.baseline)
        edges = _disparity_edges(z, ok, self.native_focal * self.baseline, self.edge_band)
        drop |= edges & (rng.random(z.shape) < self.edge_dropout)
        h, w = z.shape
        sigma_px = self.lateral_sigma_px(np.where(ok, theta, 0.0), focal)
        rows = np.clip(np.rint(np.arange(h)[:, None] + rng.normal(size=z.shape) * sigma_px),
                       0, h - 1).astype(int)
        cols = np.clip(np.rint(np.arange(w)[None, :] + rng.normal(size=z.shape) * sigma_px),
                       0, w - 1).astype(int)
        src_ok = ok[rows, cols]
        read = np.where(src_ok, z[rows, cols], 0.0)
        read_theta = theta[rows, cols]
        noisy = read + rng.normal(size=z.shape) * self.axial_sigma(read, read_theta)
        noisy[drop | ~src_ok | (read_theta > self.max_incidence)] = 0.0
        return np.maximum(noisy, 0.0)


@dataclasses.dataclass(frozen=True)
class TorqueNoise:
    """Joint torque sensor noise of the Panda (module docstring).

    Attributes:
        white: Standard deviation [N m] of the independent noise on every joint and sample.
        bias: Standard deviation [N m] of a per-joint offset, constant during one lift.
    """

    white: float = 0.03
    bias: float = 0.05

    def draw_bias(self, rng: np.random.Generator, n_joints: int = 7) -> np.ndarray:
        """One lift's offsets (n_joints,) [N m]."""
        return rng.normal(0.0, self.bias, n_joints)

    def apply(self, tau: np.ndarray, bias: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Measured torques (n, 7) [N m] for true ones (n, 7) and the lift's ``bias`` (7,)."""
        tau = np.asarray(tau, dtype=float)
        return tau + bias + rng.normal(0.0, self.white, tau.shape)


@dataclasses.dataclass(frozen=True)
class Sensing:
    """How a candidate is sensed.

    Attributes:
        ideal: True for the simulator's exact signals and privileged read-outs (the
            segmentation render's object mask, the object's true pose and contacts in the
            weighing): the behaviour before realistic sensing existed, kept so old figures
            can be reproduced. False for the sensor models and measured signals only.
        depth: The depth camera's model (realistic only).
        torque: The joint torque sensors' model (realistic only).
        map_movables: What the workspace map that realistic segmentation compares each frame
            against holds. True: the scene as the robot saw it just before the candidate was
            put down, the task's movable objects (a puck, candies, a bottle) included where
            they rest, so only the candidate (and whatever it moved) is new. False: the
            furniture and the robot only, so the movable objects are new clutter beside the
            candidate, told apart by their footprint (:mod:`.segment`).
    """

    ideal: bool = False
    depth: DepthNoise = DepthNoise()
    torque: TorqueNoise = TorqueNoise()
    map_movables: bool = True

    @property
    def name(self) -> str:
        """``"ideal"`` or ``"realistic"``."""
        return "ideal" if self.ideal else "realistic"


IDEAL = Sensing(ideal=True)
REALISTIC = Sensing()


def incidence(depth: np.ndarray, focal: float, valid: np.ndarray) -> np.ndarray:
    """Angle [rad] between each pixel's surface normal and its camera ray, (h, w).

    Normals come from differences of the back-projected depth image (camera frame): along
    each image axis the one-sided difference (forward or backward) with the smaller depth
    change, so a pixel beside a depth step takes its slope from its own surface. A pixel with
    no valid neighbour along an axis gets pi/2.
    """
    z = np.where(valid, depth, np.nan)
    h, w = z.shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    x = (u - (w - 1) / 2) * z / focal
    y = (v - (h - 1) / 2) * z / focal
    pts = np.stack([x, y, z], axis=-1)
    normal = np.cross(_smooth_side_difference(pts, 1), _smooth_side_difference(pts, 0))
    cosine = np.abs(np.sum(normal * pts, axis=-1)) / (
        np.linalg.norm(normal, axis=-1) * np.linalg.norm(pts, axis=-1))
    theta = np.arccos(np.clip(cosine, 0.0, 1.0))
    return np.where(np.isfinite(theta), theta, np.pi / 2)


def _smooth_side_difference(pts: np.ndarray, axis: int) -> np.ndarray:
    """Per pixel, the forward or backward difference of ``pts`` (h, w, 3) along an image axis,
    whichever changes depth less (NaN where neither neighbour is valid)."""
    fwd = np.full(pts.shape, np.nan)
    bwd = np.full(pts.shape, np.nan)
    diff = np.diff(pts, axis=axis)
    if axis == 1:
        fwd[:, :-1], bwd[:, 1:] = diff, diff
    else:
        fwd[:-1], bwd[1:] = diff, diff
    use_bwd = np.abs(np.nan_to_num(bwd[..., 2], nan=np.inf)) < np.abs(
        np.nan_to_num(fwd[..., 2], nan=np.inf))
    return np.where(use_bwd[..., None], bwd, fwd)


def projector_shadow(depth: np.ndarray, valid: np.ndarray, fb: float) -> np.ndarray:
    """Pixels (h, w) the projector cannot light, for a projector ``fb / focal`` [m] to the
    camera's right (``fb`` = focal length [px] x baseline [m]).

    A point at column u and depth z meets the projector's image at column ``u - fb / z``; it is
    hidden from the projector when a pixel further right in its row (a nearer surface) maps to
    a column at or left of its own.
    """
    z = np.where(valid, depth, np.inf)
    u = np.arange(z.shape[1], dtype=float)[None, :]
    up = np.where(valid, u - fb / z, np.inf)
    # the smallest projector column of the pixels strictly to the right, per row
    right_min = np.minimum.accumulate(up[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([right_min[:, 1:], np.full((z.shape[0], 1), np.inf)], axis=1)
    return valid & (up > right_min + 0.5)


def _disparity_edges(depth: np.ndarray, valid: np.ndarray, fb_native: float,
                     band: int) -> np.ndarray:
    """Pixels within ``band`` px of a step of more than one native disparity pixel."""
    disparity = np.where(valid, fb_native / np.where(valid, depth, 1.0), 0.0)
    step = np.zeros(depth.shape, dtype=bool)
    dx = np.abs(np.diff(disparity, axis=1)) > 1.0
    dy = np.abs(np.diff(disparity, axis=0)) > 1.0
    step[:, 1:] |= dx
    step[:, :-1] |= dx
    step[1:, :] |= dy
    step[:-1, :] |= dy
    if band > 1:
        from scipy.ndimage import binary_dilation

        step = binary_dilation(step, iterations=band - 1)
    return step & valid
