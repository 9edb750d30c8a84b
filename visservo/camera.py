"""The fixed ceiling camera: eq. (1) and its pixel mapping for rendering.

Normalised image coordinates m (pixel offset / focal length), right-handed image frame:
u to the right, v up, so a pixel row grows as v falls. The image origin O1 is where
m = 0; Oc is where the optical axis appears in m.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from visservo.config import CameraConfig


def camera_array(cam: CameraConfig) -> np.ndarray:
    """The kernels' camera parameter array for eq. (1)."""
    return np.array([cam.alpha1, cam.alpha2, cam.theta0, cam.px, cam.py, cam.oc1, cam.oc2,
                     math.cos(cam.theta0), math.sin(cam.theta0), cam.d_amplitude, cam.d_period])


def camera_at(cam: CameraConfig, t: float) -> CameraConfig:
    """The camera at time t (its d changes when d_amplitude is not 0)."""
    if cam.d_amplitude == 0.0:
        return cam
    k = 1 + cam.d_amplitude * math.sin(2 * math.pi * t / cam.d_period)
    return dataclasses.replace(cam, d=cam.d * k)


def world_to_image(cam: CameraConfig, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (1) on arrays: world metres to normalised image coordinates."""
    c, s = math.cos(cam.theta0), math.sin(cam.theta0)
    dx, dy = np.asarray(X) - cam.px, np.asarray(Y) - cam.py
    return cam.alpha1 * (c * dx + s * dy) + cam.oc1, cam.alpha2 * (-s * dx + c * dy) + cam.oc2


def image_to_world(cam: CameraConfig, m1: np.ndarray, m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of eq. (1) on the floor plane."""
    c, s = math.cos(cam.theta0), math.sin(cam.theta0)
    u = (np.asarray(m1) - cam.oc1) / cam.alpha1
    v = (np.asarray(m2) - cam.oc2) / cam.alpha2
    return c * u - s * v + cam.px, s * u + c * v + cam.py


def image_to_pixel(cam: CameraConfig, m1: np.ndarray, m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates to (column, row) pixels; rows grow downward."""
    f = cam.focal_px
    col = 0.5 * cam.width + f * (np.asarray(m1) - cam.oc1)
    row = 0.5 * cam.height - f * (np.asarray(m2) - cam.oc2)
    return col, row


def pixel_to_image(cam: CameraConfig, col: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(column, row) pixels to normalised image coordinates (the right-handed flip)."""
    f = cam.focal_px
    return ((np.asarray(col) - 0.5 * cam.width) / f + cam.oc1,
            (0.5 * cam.height - np.asarray(row)) / f + cam.oc2)


def corner_origin(width: int = 640, height: int = 480, fov_deg: float = 60.0) -> tuple[float, float]:
    """Oc that puts the image origin O1 at the bottom-left image corner."""
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return 0.5 * width / f, 0.5 * height / f


def chained_from_image(m1, m2, theta, theta0: float):
    """x = -R(theta - theta0) m, x3 = theta - theta0 (eq. 11 with its sign corrected)."""
    phi = np.asarray(theta) - theta0
    c, s = np.cos(phi), np.sin(phi)
    return -(c * m1 + s * m2), -(-s * m1 + c * m2), phi


def floor_footprint(cam: CameraConfig) -> np.ndarray:
    """World (X, Y) of the four image corners on the floor, shape (4, 2)."""
    cols = np.array([0.0, cam.width, cam.width, 0.0])
    rows = np.array([0.0, 0.0, cam.height, cam.height])
    X, Y = image_to_world(cam, *pixel_to_image(cam, cols, rows))
    return np.stack([X, Y], axis=1)


__all__ = ["camera_array", "world_to_image", "image_to_world", "image_to_pixel",
           "pixel_to_image", "corner_origin", "chained_from_image", "floor_footprint"]
