"""Vision in the loop: find the robot's marker in the recorded frame, with a real
camera's imperfections (frame rate, latency, pixel noise, quantisation) and an angle
sensor with its own noise.

The detector sees only pixels. It weights each pixel by how much redder than blue it is
(the marker is the one such thing on the floor) and takes the weighted centroid, in a
window around the last detection or, when it has none, around a coarse full-frame search.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np

from visservo import loop
from visservo.camera import image_to_pixel, pixel_to_image, world_to_image
from visservo.config import CameraConfig, VisionConfig
from visservo.render import ROBOT_RADIUS_M, camera_frame

WEIGHT_FLOOR = 100  # R - B below this is not marker (the floor is about -18)
MIN_COVER = 0.5  # found only if at least half of the marker's expected area shows


def marker_radius_px(cam: CameraConfig) -> float:
    return ROBOT_RADIUS_M * cam.alpha1 * cam.focal_px


def _weights(patch: np.ndarray) -> np.ndarray:
    w = patch[..., 0].astype(np.int16) - patch[..., 2].astype(np.int16) - WEIGHT_FLOOR
    return np.maximum(w, 0).astype(np.float32)


def detect_marker(img: np.ndarray, radius_px: float,
                  guess: tuple[float, float] | None = None) -> tuple[float, float] | None:
    """Sub-pixel (col, row) of the marker's centroid, or None when it is not (fully) seen."""
    h, w = img.shape[:2]
    if guess is None:
        coarse = _weights(img[::4, ::4])
        if coarse.max() <= 0:
            return None
        r, c = np.unravel_index(int(np.argmax(coarse)), coarse.shape)
        guess = (4.0 * c, 4.0 * r)
    half = int(2.5 * radius_px) + 4
    c0, r0 = max(0, int(guess[0]) - half), max(0, int(guess[1]) - half)
    c1, r1 = min(w, int(guess[0]) + half + 1), min(h, int(guess[1]) + half + 1)
    if c0 >= c1 or r0 >= r1:
        return None
    wts = _weights(img[r0:r1, c0:c1])
    if np.count_nonzero(wts) < MIN_COVER * math.pi * radius_px ** 2:
        return None
    m00 = float(wts.sum())
    col = float(wts.sum(axis=0) @ np.arange(c0, c1)) / m00
    row = float(wts.sum(axis=1) @ np.arange(r0, r1)) / m00
    return col, row


@dataclass
class FrameLog:
    """Per camera frame: time, true and detected pixel centroid, lost flag."""

    t: list[float] = field(default_factory=list)
    true_px: list[tuple[float, float]] = field(default_factory=list)
    seen_px: list[tuple[float, float]] = field(default_factory=list)
    lost: list[bool] = field(default_factory=list)
    max_frames: int = 1_000_000

    def add(self, t, true_px, seen_px, lost) -> None:
        if len(self.t) >= self.max_frames:
            for a in (self.t, self.true_px, self.seen_px, self.lost):
                del a[: len(a) // 2]
        self.t.append(t)
        self.true_px.append(true_px)
        self.seen_px.append(seen_px)
        self.lost.append(lost)

    def arrays(self) -> dict[str, np.ndarray]:
        true_px = np.array(self.true_px, float).reshape(-1, 2)
        seen = np.array(self.seen_px, float).reshape(-1, 2)
        return {"t": np.array(self.t), "true_col": true_px[:, 0], "true_row": true_px[:, 1],
                "col": seen[:, 0], "row": seen[:, 1], "lost": np.array(self.lost, bool)}


class VisionSensor:
    """The camera and the angle sensor: one measurement per frame, delayed and noisy."""

    def __init__(self, vcfg: VisionConfig, max_frames: int = 1_000_000) -> None:
        self.cfg = vcfg
        self.rng = np.random.default_rng(vcfg.seed)
        self.queue: collections.deque = collections.deque(maxlen=vcfg.latency_frames + 1)
        self.last_px: tuple[float, float] | None = None
        self.lost_since: float | None = None
        self.log = FrameLog(max_frames=max_frames)

    def configure(self, vcfg: VisionConfig) -> None:
        """New imperfections; the noise stream and the frames in flight carry on."""
        if vcfg.latency_frames != self.cfg.latency_frames:
            self.queue = collections.deque(self.queue, maxlen=vcfg.latency_frames + 1)
        self.cfg = vcfg

    def measure(self, cam: CameraConfig, X: float, Y: float, theta: float, t: float,
                last_command: tuple[float, float]) -> np.ndarray:
        """The run_loop measurement array for the control instant at t."""
        img = camera_frame(cam, X, Y, theta)
        px = detect_marker(img, marker_radius_px(cam), self.last_px)
        if px is None and self.last_px is not None:
            px = detect_marker(img, marker_radius_px(cam), None)  # lost track: search all
        self.last_px = px
        if px is not None:
            px = self._imperfect(px)
        self.queue.append(px)
        used = self.queue[0]  # the frame taken latency_frames ago (or the oldest so far)
        true_px = tuple(float(v) for v in image_to_pixel(cam, *world_to_image(cam, X, Y)))
        self.log.add(t, true_px, used if used is not None else (math.nan, math.nan),
                     used is None)
        if used is None:
            return self._lost(t, last_command)
        self.lost_since = None
        th = theta + (self.rng.normal(0.0, self.cfg.theta_noise) if self.cfg.theta_noise else 0.0)
        m1, m2 = pixel_to_image(cam, used[0], used[1])
        meas = np.zeros(loop.N_MEAS)
        meas[0], meas[1], meas[2], meas[3] = loop.MEAS_MEASURED, float(m1), float(m2), th
        return meas

    def _imperfect(self, px: tuple[float, float]) -> tuple[float, float]:
        col, row = px
        if self.cfg.pixel_noise > 0:
            col += self.rng.normal(0.0, self.cfg.pixel_noise)
            row += self.rng.normal(0.0, self.cfg.pixel_noise)
        if self.cfg.quantize:
            col, row = float(round(col)), float(round(row))
        return col, row

    def _lost(self, t: float, last_command: tuple[float, float]) -> np.ndarray:
        """Out of view: hold the last command for lost_hold seconds, then stop."""
        if self.lost_since is None:
            self.lost_since = t
        meas = np.zeros(loop.N_MEAS)
        meas[0] = loop.MEAS_LOST
        if t - self.lost_since < self.cfg.lost_hold:
            meas[4], meas[5] = last_command
        return meas

    @property
    def lost(self) -> bool:
        return self.lost_since is not None


def stability_bound_eps(d: float, Vd: float, k1: float, period: float) -> float:
    """Smallest eps for which sat(e1/eps) under sample-and-hold with period T is stable
    (no latency): eps > d Vd T / (2 - d k1 T) (model.md §4); inf when d k1 T >= 2."""
    den = 2.0 - d * k1 * period
    return math.inf if den <= 0 else d * Vd * period / den
