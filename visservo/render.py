"""What the fixed ceiling camera sees, drawn with OpenCV in normalised image coordinates.

``render_camera_view`` is a pure function of the camera and a ``CameraView`` (poses and
trails in image coordinates m). Everything that depends only on the camera and the
reference path (floor, 0.5 m grid, image axes, O1, Oc, the path) is drawn once into a
background that is cached by those inputs, so a frame costs a copy plus a few primitives.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import cv2
import numpy as np

from visservo.camera import floor_footprint, image_to_pixel, world_to_image
from visservo.config import CameraConfig

# RGB colours (the array is RGB; cv2 just writes the triples we give it).
FLOOR = (46, 52, 64)
GRID = (78, 88, 104)
PATH = (90, 210, 120)
AXIS_U = (235, 90, 90)
AXIS_V = (90, 220, 120)
TEXT = (240, 240, 240)
OC_MARK = (255, 220, 80)
ROBOT = (255, 140, 0)
ROBOT_EDGE = (255, 255, 255)
GHOST = (170, 170, 255)
ROBOT_TRAIL = (230, 120, 20)
GHOST_TRAIL = (110, 110, 200)

GRID_STEP_M = 0.5
ROBOT_RADIUS_M = 0.08  # draw size of the robot disc on the floor
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_CACHE_SIZE = 8
_background_cache: OrderedDict[tuple, np.ndarray] = OrderedDict()


@dataclass(frozen=True, eq=False)
class CameraView:
    """One frame's dynamic content, all in normalised image coordinates.

    robot, ghost: (m1, m2, phi) with phi = heading relative to the image u axis
    (theta - theta0). Trails: arrays of shape (N, 2) of m. path: (N, 2) of m, static.
    """

    robot: tuple[float, float, float]
    ghost: tuple[float, float, float] | None = None
    robot_trail: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    ghost_trail: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    path: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    t: float = 0.0
    e_norm: float = 0.0
    # vision: the centroid the controller used (pixels), and whether the robot was lost
    detected_px: tuple[float, float] | None = None
    lost: bool = False
    # teach: "TEACH" while the pendant drives, "REC 12.3 s" while the camera records
    teach_label: str = ""


def _px(cam: CameraConfig, m: np.ndarray) -> np.ndarray:
    """(N, 2) image coordinates to (N, 1, 2) int32 pixel points for cv2 (sub-pixel shift 4)."""
    col, row = image_to_pixel(cam, m[:, 0], m[:, 1])
    return (np.stack([col, row], axis=1) * 16.0).round().astype(np.int32).reshape(-1, 1, 2)


def _pt(cam: CameraConfig, m1: float, m2: float) -> tuple[int, int]:
    col, row = image_to_pixel(cam, m1, m2)
    return int(round(float(col))), int(round(float(row)))


MAX_GRID_LINES = 60


def grid_step(span_m: float) -> float:
    """0.5 m, or a coarser 1-2-5 step so that a very high camera draws at most ~60 lines."""
    step = GRID_STEP_M
    for k in range(40):
        if span_m / step <= MAX_GRID_LINES:
            break
        step = GRID_STEP_M * (2, 5, 10)[k % 3] * 10 ** (k // 3)
    return step


def _draw_grid(img: np.ndarray, cam: CameraConfig) -> None:
    """World lines every 0.5 m over the floor footprint, through eq. (1)."""
    fp = floor_footprint(cam)
    lo, hi = fp.min(axis=0), fp.max(axis=0)
    step = grid_step(float(np.max(hi - lo)))
    for axis in (0, 1):
        start = math.floor(lo[axis] / step) * step
        for g in np.arange(start, hi[axis] + step, step):
            ends = np.array([[g, lo[1 - axis]], [g, hi[1 - axis]]])
            if axis == 1:
                ends = ends[:, ::-1]
            m = np.stack(world_to_image(cam, ends[:, 0], ends[:, 1]), axis=1)
            width = 2 if abs(g) < 1e-9 else 1  # the world X and Y axes a little bolder
            cv2.polylines(img, [_px(cam, m)], False, GRID, width, cv2.LINE_AA, shift=4)


def _draw_axes(img: np.ndarray, cam: CameraConfig) -> None:
    """Image axes u (right) and v (up) from O1, and the optical-axis point Oc."""
    o = _pt(cam, 0.0, 0.0)
    # O1 sits on the image corner in the presets: nudge the mark inside so it shows.
    o_in = (min(max(o[0], 6), cam.width - 7), min(max(o[1], 6), cam.height - 7))
    length = 0.12 * cam.width
    tip_u = (int(o_in[0] + length), o_in[1])
    tip_v = (o_in[0], int(o_in[1] - length))
    cv2.arrowedLine(img, o_in, tip_u, AXIS_U, 2, cv2.LINE_AA, tipLength=0.15)
    cv2.arrowedLine(img, o_in, tip_v, AXIS_V, 2, cv2.LINE_AA, tipLength=0.15)
    cv2.putText(img, "u", (tip_u[0] - 14, tip_u[1] - 8), _FONT, 0.6, AXIS_U, 2, cv2.LINE_AA)
    cv2.putText(img, "v", (tip_v[0] + 8, tip_v[1] + 14), _FONT, 0.6, AXIS_V, 2, cv2.LINE_AA)
    cv2.circle(img, o_in, 5, TEXT, -1, cv2.LINE_AA)
    cv2.putText(img, "O1", (o_in[0] + 8, o_in[1] - 8), _FONT, 0.55, TEXT, 1, cv2.LINE_AA)
    c = _pt(cam, cam.oc1, cam.oc2)
    cv2.drawMarker(img, c, OC_MARK, cv2.MARKER_CROSS, 18, 2, cv2.LINE_AA)
    cv2.putText(img, "Oc", (c[0] + 8, c[1] - 8), _FONT, 0.55, OC_MARK, 1, cv2.LINE_AA)


def background(cam: CameraConfig, path: np.ndarray) -> np.ndarray:
    """The static layers (floor, grid, axes, reference path); cached by camera and path."""
    key = (cam, path.shape, hash(np.ascontiguousarray(path).tobytes()))
    img = _background_cache.get(key)
    if img is None:
        img = np.empty((cam.height, cam.width, 3), np.uint8)
        img[:] = FLOOR
        _draw_grid(img, cam)
        if len(path) > 1:
            cv2.polylines(img, [_px(cam, path)], True, PATH, 2, cv2.LINE_AA, shift=4)
        _draw_axes(img, cam)
        img.setflags(write=False)  # shared between frames: never drawn on
        _background_cache[key] = img
        while len(_background_cache) > _CACHE_SIZE:
            _background_cache.popitem(last=False)
    return img


def _draw_robot(img: np.ndarray, cam: CameraConfig, pose: tuple[float, float, float],
                radius: int, ghost: bool) -> None:
    """A disc with a heading nose; the ghost is an outline so the robot stays visible on it."""
    m1, m2, phi = pose
    if not (math.isfinite(m1) and math.isfinite(m2) and math.isfinite(phi)):
        return
    c = _pt(cam, m1, m2)
    # Heading in pixels: image u is +col, image v is -row (the right-handed flip).
    nose = (int(c[0] + 1.8 * radius * math.cos(phi)), int(c[1] - 1.8 * radius * math.sin(phi)))
    if ghost:
        cv2.circle(img, c, radius, GHOST, 2, cv2.LINE_AA)
        cv2.line(img, c, nose, GHOST, 2, cv2.LINE_AA)
    else:
        cv2.line(img, c, nose, ROBOT_EDGE, 3, cv2.LINE_AA)
        cv2.circle(img, c, radius, ROBOT, -1, cv2.LINE_AA)
        cv2.circle(img, c, radius, ROBOT_EDGE, 1, cv2.LINE_AA)


def _draw_trail(img: np.ndarray, cam: CameraConfig, trail: np.ndarray, colour) -> None:
    trail = trail[np.isfinite(trail).all(axis=1)]
    if len(trail) > 1:
        cv2.polylines(img, [_px(cam, trail)], False, colour, 2, cv2.LINE_AA, shift=4)


def _draw_hud(img: np.ndarray, t: float, e_norm: float) -> None:
    text = f"t = {t:7.2f} s   |e| = {e_norm:.2e}"
    cv2.rectangle(img, (0, 0), (300, 26), (20, 22, 28), -1)
    cv2.putText(img, text, (8, 18), _FONT, 0.5, TEXT, 1, cv2.LINE_AA)


def robot_radius_px(cam: CameraConfig) -> int:
    """The robot disc radius in pixels: its floor size seen from the camera height."""
    return max(5, int(round(ROBOT_RADIUS_M * cam.alpha1 * cam.focal_px)))


def render_camera_view(cam: CameraConfig, view: CameraView,
                       bg: np.ndarray | None = None) -> np.ndarray:
    """The camera image (H x W x 3 uint8 RGB) of the view; bg: background(cam, view.path)."""
    img = (background(cam, view.path) if bg is None else bg).copy()
    _draw_trail(img, cam, view.ghost_trail, GHOST_TRAIL)
    _draw_trail(img, cam, view.robot_trail, ROBOT_TRAIL)
    radius = robot_radius_px(cam)
    if view.ghost is not None:
        _draw_robot(img, cam, view.ghost, radius, ghost=True)
    _draw_robot(img, cam, view.robot, radius, ghost=False)
    _draw_vision(img, cam, view)
    _draw_hud(img, view.t, view.e_norm)
    if view.teach_label:
        _draw_teach(img, cam, view.teach_label)
    return img


def _draw_teach(img: np.ndarray, cam: CameraConfig, label: str) -> None:
    """Top right: a red dot and the label while recording, the label alone while teaching."""
    x0 = cam.width - 170
    cv2.rectangle(img, (x0, 0), (cam.width, 26), (20, 22, 28), -1)
    if label.startswith("REC"):
        cv2.circle(img, (x0 + 14, 13), 7, LOST, -1, cv2.LINE_AA)
    cv2.putText(img, label, (x0 + 28, 18), _FONT, 0.5, TEXT, 1, cv2.LINE_AA)


DETECTED = (0, 230, 255)
LOST = (255, 70, 70)


def _draw_vision(img: np.ndarray, cam: CameraConfig, view: CameraView) -> None:
    """What vision saw: a cross at the measured centroid, the error to the truth, or LOST."""
    if view.lost:
        cv2.rectangle(img, (cam.width // 2 - 150, cam.height - 44),
                      (cam.width // 2 + 150, cam.height - 12), (40, 10, 10), -1)
        cv2.putText(img, "ROBOT OUT OF VIEW", (cam.width // 2 - 128, cam.height - 20), _FONT,
                    0.8, LOST, 2, cv2.LINE_AA)
        return
    if view.detected_px is None or not all(math.isfinite(v) for v in view.detected_px):
        return
    col, row = view.detected_px
    c = (int(round(col)), int(round(row)))
    cv2.drawMarker(img, c, DETECTED, cv2.MARKER_CROSS, 26, 2, cv2.LINE_AA)
    tc, tr = image_to_pixel(cam, view.robot[0], view.robot[1])
    err = math.hypot(col - float(tc), row - float(tr))
    cv2.putText(img, f"vision {err:.2f} px", (c[0] + 14, c[1] + 24), _FONT, 0.45, DETECTED,
                1, cv2.LINE_AA)


# -- the frame the camera records (what vision measures): floor, grid and the robot only --
MARKER = (255, 140, 0)  # the robot's disc: the one strongly red-not-blue thing on the floor
_frame_cache: OrderedDict[CameraConfig, np.ndarray] = OrderedDict()


def floor_frame(cam: CameraConfig) -> np.ndarray:
    """The empty floor as the camera records it (no overlays); cached per camera."""
    img = _frame_cache.get(cam)
    if img is None:
        img = np.empty((cam.height, cam.width, 3), np.uint8)
        img[:] = FLOOR
        _draw_grid(img, cam)
        img.setflags(write=False)
        _frame_cache[cam] = img
        while len(_frame_cache) > _CACHE_SIZE:
            _frame_cache.popitem(last=False)
    return img


def camera_frame(cam: CameraConfig, X: float, Y: float, theta: float) -> np.ndarray:
    """The recorded frame (H x W x 3 uint8 RGB) with the robot at world pose (X, Y, theta).

    The disc is drawn anti-aliased at 1/16 pixel, so its centroid carries sub-pixel
    information; a white nose shows the heading (vision ignores it).
    """
    img = floor_frame(cam).copy()
    m1, m2 = world_to_image(cam, X, Y)
    col, row = image_to_pixel(cam, m1, m2)
    if not (math.isfinite(col) and math.isfinite(row)) or abs(col) > 1e5 or abs(row) > 1e5:
        return img
    r = ROBOT_RADIUS_M * cam.alpha1 * cam.focal_px
    c16 = (int(round(col * 16)), int(round(row * 16)))
    phi = theta - cam.theta0
    nose = (int(round((col + 1.6 * r * math.cos(phi)) * 16)),
            int(round((row - 1.6 * r * math.sin(phi)) * 16)))
    cv2.line(img, c16, nose, ROBOT_EDGE, 3, cv2.LINE_AA, shift=4)
    cv2.circle(img, c16, int(round(r * 16)), MARKER, -1, cv2.LINE_AA, shift=4)
    return img
