"""The 3D scene: floor, reference path, the ceiling camera, the two robots, trails.

Static parts are (re)built only when the camera or the reference changes; per frame only
two poses and one error line move, so the scene costs a few hundred bytes a frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import viser
import viser.transforms as vtf

from visservo.camera import floor_footprint
from visservo.config import CameraConfig, Config
from visservo.references import lap_time, path_points, reference_from_config

ROBOT_COLOUR = (255, 140, 0)
GHOST_COLOUR = (120, 120, 255)
PATH_COLOUR = (40, 170, 90)  # green in the 3D view and the camera image
Z_LIFT = 0.003  # lines just above the floor so the grid does not hide them


@dataclass
class SceneHandles:
    robot: viser.FrameHandle
    ghost: viser.FrameHandle
    error_line: viser.LineSegmentsHandle
    frustum: viser.CameraFrustumHandle | None = None
    baselines: dict | None = None  # law -> robot frame, shown while comparing
    optical_axis: viser.LineSegmentsHandle | None = None
    footprint: viser.LineSegmentsHandle | None = None


BASELINE_COLOURS = {"kanayama": (214, 40, 40), "adaptive": (47, 158, 68)}


def _cylinder(radius: float, width: float, n: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A wheel: a cylinder whose axis is the body y axis."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(a), np.zeros(n), radius * np.sin(a)], axis=1)
    verts = np.concatenate([ring + [0, -width / 2, 0], ring + [0, width / 2, 0],
                            [[0, -width / 2, 0], [0, width / 2, 0]]])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return verts.astype(np.float32), np.array(faces, np.uint32)


def add_robot(scene, name: str, colour: tuple[int, int, int],
              opacity: float | None) -> viser.FrameHandle:
    """A unicycle: box body, two wheels and a nose pointing along the heading (+x)."""
    frame = scene.add_frame(name, show_axes=False)
    scene.add_box(f"{name}/body", dimensions=(0.24, 0.14, 0.07), color=colour,
                  opacity=opacity, position=(0.0, 0.0, 0.07))
    verts, faces = _cylinder(0.045, 0.03)
    for side, y in (("left", 0.09), ("right", -0.09)):
        scene.add_mesh_simple(f"{name}/wheel_{side}", verts, faces, color=(40, 40, 40),
                              opacity=opacity, position=(0.0, y, 0.045), side="double")
    scene.add_box(f"{name}/nose", dimensions=(0.08, 0.05, 0.04), color=(250, 250, 250),
                  opacity=opacity, position=(0.15, 0.0, 0.07))
    return frame


def camera_pose(cam: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(wxyz, position) of the ceiling camera: H = 1/d above C, image u along θ0.

    viser frustums use the OpenCV camera frame: +z forward (down to the floor), +x the
    image u axis, +y image-down = -(image v) = (sin θ0, -cos θ0, 0).
    """
    c, s = math.cos(cam.theta0), math.sin(cam.theta0)
    rot = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    return vtf.SO3.from_matrix(rot).wxyz, np.array([cam.px, cam.py, cam.height_m])


def _closed_segments(xy: np.ndarray, z: float = Z_LIFT, closed: bool = True) -> np.ndarray:
    pts = np.concatenate([xy, xy[:1]]) if closed else xy
    p3 = np.concatenate([pts, np.full((len(pts), 1), z)], axis=1).astype(np.float32)
    return np.stack([p3[:-1], p3[1:]], axis=1)


def build_static(server: viser.ViserServer) -> SceneHandles:
    """Grid, robots and error line; camera and path come from update_camera/update_path."""
    scene = server.scene
    scene.add_grid("/floor", width=8.0, height=8.0, cell_size=0.5, section_size=1.0,
                   plane_color=(235, 235, 235), plane_opacity=0.6)
    robot = add_robot(scene, "/robot", ROBOT_COLOUR, None)
    ghost = add_robot(scene, "/ghost", GHOST_COLOUR, 0.35)
    error = scene.add_line_segments("/error", np.zeros((1, 2, 3), np.float32), (220, 30, 30),
                                    thickness=4.0, thickness_units="screen")
    baselines = {}
    for law, colour in BASELINE_COLOURS.items():
        baselines[law] = add_robot(scene, f"/baseline_{law}", colour, 0.85)
        baselines[law].visible = False
    return SceneHandles(robot, ghost, error, baselines=baselines)


def update_path(server: viser.ViserServer, cfg: Config) -> None:
    ref = reference_from_config(cfg.reference, cfg.camera)
    duration = lap_time(ref)
    closed = math.isfinite(duration)
    xy = path_points(ref, duration if closed else 20.0, 300)
    server.scene.add_line_segments("/path", _closed_segments(xy, closed=closed), PATH_COLOUR,
                                   thickness=3.0, thickness_units="screen")


def update_camera(server: viser.ViserServer, handles: SceneHandles, cam: CameraConfig,
                  image: np.ndarray | None) -> None:
    """(Re)place the frustum, its optical axis and its floor footprint for cam."""
    wxyz, pos = camera_pose(cam)
    vfov = 2 * math.atan(0.5 * cam.height / cam.focal_px)
    scene = server.scene
    handles.frustum = scene.add_camera_frustum(
        "/camera", fov=vfov, aspect=cam.width / cam.height, scale=0.5, color=(30, 30, 30),
        image=image, format="jpeg", jpeg_quality=60, wxyz=wxyz, position=pos)
    axis = np.array([[pos, [cam.px, cam.py, 0.0]]], np.float32)
    handles.optical_axis = scene.add_line_segments(
        "/optical_axis", axis, (230, 180, 0), thickness=2.0, thickness_units="screen")
    handles.footprint = scene.add_line_segments(
        "/footprint", _closed_segments(floor_footprint(cam)), (230, 180, 0), thickness=2.0,
        thickness_units="screen")


def move_camera(handles: SceneHandles, cam: CameraConfig) -> None:
    """Follow d(t): the frustum at H = 1/d(t), its axis and its (growing) footprint."""
    if handles.frustum is None or handles.optical_axis is None:
        return
    _, pos = camera_pose(cam)
    handles.frustum.position = pos
    handles.optical_axis.points = np.array([[pos, [cam.px, cam.py, 0.0]]], np.float32)
    handles.footprint.points = _closed_segments(floor_footprint(cam))


def set_pose(frame: viser.FrameHandle, X: float, Y: float, theta: float) -> None:
    if math.isfinite(X) and math.isfinite(Y) and math.isfinite(theta):
        frame.position = (X, Y, 0.0)
        frame.wxyz = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def trail_segments(xy: np.ndarray) -> np.ndarray:
    """(N, 2) floor points as (N-1, 2, 3) line segments; a dummy one when too short."""
    xy = xy[np.isfinite(xy).all(axis=1)]
    if len(xy) < 2:
        return np.zeros((1, 2, 3), np.float32)
    return _closed_segments(xy, z=2 * Z_LIFT, closed=False)


def update_trails(server: viser.ViserServer, robot_xy: np.ndarray, ghost_xy: np.ndarray) -> None:
    server.scene.add_line_segments("/trail_robot", trail_segments(robot_xy), ROBOT_COLOUR,
                                   thickness=2.0, thickness_units="screen")
    server.scene.add_line_segments("/trail_ghost", trail_segments(ghost_xy), GHOST_COLOUR,
                                   thickness=2.0, thickness_units="screen")
