"""Camera geometry and what one depth camera shot delivers.

:class:`CameraPose` is a pinhole camera in the world frame (projection and back-projection);
:class:`DepthFrame` is one shot of it: the depth image the sensor reported, and, depending on
the sensing, either the simulator's object mask (ideal sensing) or the depth the workspace map
predicts without the candidate (realistic sensing, for change detection).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from toolanalogy_reasoner.errors import ReasonerError

__all__ = ["CameraPose", "DepthFrame", "ObjectNotObservedError", "PerceptionError"]

_CLOSEUP_FOVY = 45.0  # [deg] vertical field of view of the close-up camera


class PerceptionError(ReasonerError, ValueError):
    """The object cannot be observed or measured as asked (not visible, not graspable...)."""


class ObjectNotObservedError(PerceptionError):
    """The scene's camera did not see the object (nothing of it stood out in any view).

    A fact about the candidate in its scene, not a bad argument: the Selector reports such a
    candidate as not observed and rejects it, since a robot cannot pick what it cannot see.
    """


@dataclasses.dataclass(frozen=True)
class CameraPose:
    """A pinhole camera in the world frame (MuJoCo / OpenGL convention).

    Attributes:
        position: Optical centre (3,) [m].
        rotation: Camera-to-world rotation (3, 3); its columns are the camera's x (image right),
            y (image up) and z axes; the camera looks along -z.
        fovy: Vertical field of view [deg].
        width: Image width [px].
        height: Image height [px].
    """

    position: np.ndarray
    rotation: np.ndarray
    fovy: float
    width: int
    height: int

    @property
    def forward(self) -> np.ndarray:
        """Viewing direction (3,), a unit vector."""
        return -self.rotation[:, 2]

    @property
    def intrinsics(self) -> np.ndarray:
        """The (3, 3) pinhole matrix K [px] (square pixels, principal point at the centre)."""
        f = 0.5 * self.height / np.tan(0.5 * np.deg2rad(self.fovy))
        return np.array(
            [[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]]
        )

    @classmethod
    def look_at(
        cls,
        eye: np.ndarray,
        target: np.ndarray,
        *,
        fovy: float = _CLOSEUP_FOVY,
        width: int = 320,
        height: int = 240,
    ) -> CameraPose:
        """A camera at ``eye`` (3,) [m] looking at ``target`` (3,) [m], image up towards +z.

        Raises:
            PerceptionError: If eye and target coincide, or the view is straight up or down.
        """
        eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
        forward = target - eye
        norm = np.linalg.norm(forward)
        if norm < 1e-9:
            raise PerceptionError("a camera's eye and target must differ")
        forward /= norm
        right = np.cross(forward, [0.0, 0.0, 1.0])
        if np.linalg.norm(right) < 1e-6:
            raise PerceptionError(
                "a look-at camera cannot look straight up or down (its image 'up' is "
                "undefined); tilt it a little"
            )
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        rotation = np.column_stack([right, up, -forward])
        return cls(eye, rotation, float(fovy), int(width), int(height))

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (n, 3) [m] to pixels.

        Returns:
            ``(uv, depth)``: pixel coordinates (n, 2) (column, row; row 0 at the top) and depth
            along the optical axis (n,) [m] (<= 0 behind the camera).
        """
        cam = (np.asarray(points, dtype=float) - self.position) @ self.rotation
        depth = -cam[:, 2]
        k = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = k[0, 2] + k[0, 0] * cam[:, 0] / depth
            v = k[1, 2] - k[1, 1] * cam[:, 1] / depth
        return np.stack([u, v], axis=1), depth

    def back_project(self, depth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """World points (n, 3) [m] of the pixels of a depth image (h, w) [m] selected by mask."""
        h, w = depth.shape
        if (w, h) != (self.width, self.height):
            raise PerceptionError(
                f"depth image is {w}x{h} px, the camera is {self.width}x{self.height} px"
            )
        v, u = np.nonzero(np.ones_like(depth, dtype=bool) if mask is None else mask)
        z = depth[v, u].astype(float)
        k = self.intrinsics
        cam = np.stack([(u - k[0, 2]) * z / k[0, 0], -(v - k[1, 2]) * z / k[1, 1], -z], axis=1)
        return cam @ self.rotation.T + self.position

    @property
    def focal(self) -> float:
        """Focal length [px] (square pixels)."""
        return float(self.intrinsics[0, 0])


@dataclasses.dataclass(frozen=True)
class DepthFrame:
    """One shot of a depth camera, as a candidate's scene delivers it.

    Attributes:
        camera: The camera that took it.
        depth: Depth along the optical axis (h, w) [m]; 0 where the sensor returned nothing.
        object_mask: (h, w) bool, the candidate's pixels by the simulator's segmentation render
            (ideal sensing only; None otherwise).
        reference: (h, w) [m] the depth the robot's map of the workspace predicts for this
            camera without the candidate: the furniture (table, shelf, bowl, obstacles), the
            robot itself at its measured joint angles and, with ``Sensing.map_movables`` (the
            default), the task's movable objects (a puck, candies, a bottle) where they rest,
            as a scan of the workspace taken just before the candidate was put down and the
            robot's own model give it. Realistic sensing only (None otherwise); 0 where the
            map has no surface.
        frames: How many frames ``depth`` averages (its noise is the depth model's divided by
            the square root of this).
    """

    camera: CameraPose
    depth: np.ndarray
    object_mask: np.ndarray | None = None
    reference: np.ndarray | None = None
    frames: int = 1
