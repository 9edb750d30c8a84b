"""Reference robots: world poses with nu_d(t), omega_d(t) in closed form.

A reference is a kernel kind plus a parameter array (see ``kernels.reference_sample``);
``sample`` evaluates it at a phase s (seconds of reference time). The paper's
constant (nu_d, omega_d) reference is given by its chained coordinates xd(0) and is
placed in the world through the camera.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from visservo import kernels as K
from visservo.camera import camera_array, image_to_world
from visservo.config import CameraConfig, ReferenceConfig

KINDS = {"constant": K.REF_CONSTANT, "circle": K.REF_CIRCLE, "figure8": K.REF_FIGURE8,
         "recorded": K.REF_TABLE}


@dataclass(frozen=True)
class Reference:
    """A closed-form reference: kind code and parameters for ``kernels.reference_sample``."""

    kind: int
    params: tuple[float, ...]

    @functools.cached_property
    def array(self) -> np.ndarray:
        return np.array(self.params, dtype=float)

    def sample(self, s: float) -> tuple[float, float, float, float, float]:
        """(X, Y, theta, nu_d, omega_d) at phase s."""
        return K.reference_sample(self.kind, self.array, float(s))

    def sample_many(self, s: np.ndarray) -> np.ndarray:
        """Rows of (X, Y, theta, nu_d, omega_d) at each phase in s."""
        arr = self.array
        return np.array([K.reference_sample(self.kind, arr, float(v)) for v in np.ravel(s)])


def constant_start_pose(ref: ReferenceConfig, cam: CameraConfig) -> tuple[float, float, float]:
    """World start pose of the constant reference from its chained xd(0), through eq. (1)."""
    m1, m2 = K.unchained(ref.xd1, ref.xd2, ref.xd3)
    X, Y = K.image_to_world(m1, m2, camera_array(cam))
    return X, Y, ref.xd3 + cam.theta0


def reference_from_config(ref: ReferenceConfig, cam: CameraConfig) -> Reference:
    if ref.kind == "constant":
        X, Y, th = constant_start_pose(ref, cam)
        return Reference(K.REF_CONSTANT, (X, Y, th, ref.speed, ref.omega))
    if ref.kind == "recorded":
        return Reference(K.REF_TABLE, _table(ref.file, cam))
    cx, cy = ref.cx, ref.cy
    if ref.on_image_origin:
        cx, cy = (float(v) for v in image_to_world(cam, 0.0, 0.0))
    if ref.kind == "circle":
        return Reference(K.REF_CIRCLE, (cx, cy, ref.radius, ref.speed, -0.5 * math.pi))
    return Reference(K.REF_FIGURE8, (cx, cy, ref.ax, ref.ay, ref.period))


@functools.lru_cache(maxsize=8)
def _table_cached(path: str, mtime: float, cam: CameraConfig) -> tuple[float, ...]:
    from visservo.recording import load_recording, reference_table

    return reference_table(load_recording(path), cam)


def _table(path: str, cam: CameraConfig) -> tuple[float, ...]:
    import os

    try:
        mtime = os.stat(path).st_mtime
    except OSError:
        mtime = -1.0
    return _table_cached(path, mtime, cam)


def path_points(ref: Reference, duration: float, n: int = 400) -> np.ndarray:
    """World (X, Y) along the reference over [0, duration] (one lap for closed paths)."""
    s = np.linspace(0.0, duration, n)
    return ref.sample_many(s)[:, :2]


def lap_time(ref: Reference) -> float:
    """Time of one lap of a closed reference path at rate 1 (inf for a straight line)."""
    kind, p = ref.kind, ref.params
    if kind == K.REF_TABLE:
        return p[1] * (p[0] - 1)  # the recording's duration
    if kind == K.REF_FIGURE8:
        return p[4]
    if kind == K.REF_CIRCLE:
        return 2 * math.pi * p[2] / abs(p[3]) if p[3] else math.inf
    return 2 * math.pi / abs(p[4]) if p[4] else math.inf
