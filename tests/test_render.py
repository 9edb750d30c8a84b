"""The synthetic camera view: shape, the robot at its true pixel, the right-handed flip."""

from __future__ import annotations

import time

import numpy as np
import pytest

from visservo import camera, config, references
from visservo.render import ROBOT, CameraView, background, render_camera_view


@pytest.fixture(scope="module")
def cam():
    return config.load("figure8").camera


@pytest.fixture(scope="module")
def path(cam):
    cfg = config.load("figure8")
    ref = references.reference_from_config(cfg.reference, cfg.camera)
    pw = references.path_points(ref, references.lap_time(ref), 200)
    return np.stack(camera.world_to_image(cam, pw[:, 0], pw[:, 1]), axis=1)


def _view(cam, X: float, Y: float, path=None, **kw) -> CameraView:
    m1, m2 = camera.world_to_image(cam, X, Y)
    return CameraView(robot=(float(m1), float(m2), 0.0),
                      path=np.empty((0, 2)) if path is None else path, **kw)


def test_shape_and_dtype(cam, path):
    img = render_camera_view(cam, _view(cam, 0.2, 0.1, path, t=1.0, e_norm=0.1))
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8


def test_robot_marker_at_its_true_pixel(cam):
    X, Y = 0.4, -0.3
    img = render_camera_view(cam, _view(cam, X, Y))
    col, row = camera.image_to_pixel(cam, *camera.world_to_image(cam, X, Y))
    c, r = int(round(float(col))), int(round(float(row)))
    patch = img[r - 2:r + 3, c - 2:c + 3].reshape(-1, 3)
    assert (patch == ROBOT).all(axis=1).all()
    # ... and not somewhere else: far from it there is no robot colour at all
    far = img[:, : max(0, c - 40)].reshape(-1, 3)
    assert not (far == ROBOT).all(axis=1).any()


def test_moving_the_robot_changes_the_image(cam, path):
    a = render_camera_view(cam, _view(cam, 0.0, 0.0, path))
    b = render_camera_view(cam, _view(cam, 0.3, 0.0, path))
    assert (a != b).any()


def test_right_handed_flip_larger_v_is_a_smaller_row(cam):
    def robot_row(m2: float) -> float:
        img = render_camera_view(cam, CameraView(robot=(cam.oc1, m2, 0.0)))
        rows, _ = np.nonzero((img == ROBOT).all(axis=2))
        return rows.mean()

    assert robot_row(cam.oc2 + 0.1) < robot_row(cam.oc2) - 10


def test_background_is_cached_and_not_written(cam, path):
    bg = background(cam, path)
    assert background(cam, path) is bg
    render_camera_view(cam, _view(cam, 0.0, 0.0, path))
    assert not bg.flags.writeable


def test_render_is_fast(cam, path):
    trail = path[:300]
    view = CameraView((0.3, 0.2, 0.5), (0.35, 0.25, 0.4), trail, trail, path, 3.0, 0.01)
    render_camera_view(cam, view)
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        render_camera_view(cam, view)
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 2e-3


def test_vision_overlay_shows_the_detection_and_the_lost_state(cam):
    from visservo.render import DETECTED

    plain = render_camera_view(cam, _view(cam, 0.0, 0.0))
    col, row = 100.0, 120.0  # a detection away from the robot, to see it apart
    seen = render_camera_view(cam, _view(cam, 0.0, 0.0, detected_px=(col, row)))
    assert tuple(seen[120, 100]) == DETECTED and tuple(plain[120, 100]) != DETECTED
    lost = render_camera_view(cam, _view(cam, 0.0, 0.0, lost=True))
    band = (slice(cam.height - 44, cam.height - 12), slice(cam.width // 2 - 150, cam.width // 2 + 150))
    assert np.mean(np.abs(lost[band].astype(int) - plain[band].astype(int))) > 10


def test_a_very_high_camera_draws_a_coarse_grid():
    from visservo.render import MAX_GRID_LINES, floor_frame, grid_step

    assert grid_step(3.0) == 0.5 and grid_step(300.0) >= 5.0
    far = config.load("figure8").camera.__class__(d=1e-6)  # a camera 1000 km up
    fp = camera.floor_footprint(far)
    span = float(np.max(fp.max(axis=0) - fp.min(axis=0)))
    assert span / grid_step(span) <= MAX_GRID_LINES
    assert floor_frame(far).shape == (480, 640, 3)


def test_teach_label_is_drawn_top_right_with_a_red_dot_when_recording():
    from visservo.config import CameraConfig
    from visservo.render import CameraView, render_camera_view

    cam = CameraConfig()
    plain = render_camera_view(cam, CameraView(robot=(0.1, 0.1, 0.0)))
    teach = render_camera_view(cam, CameraView(robot=(0.1, 0.1, 0.0), teach_label="TEACH"))
    rec = render_camera_view(cam, CameraView(robot=(0.1, 0.1, 0.0), teach_label="REC 1.0 s"))
    corner = (slice(0, 26), slice(cam.width - 170, cam.width))
    assert (plain[corner] != teach[corner]).any()
    assert (plain[:, : cam.width - 170] == teach[:, : cam.width - 170]).all()
    dot = rec[13, cam.width - 156]
    assert dot[0] > 200 and dot[2] < 120  # red
    assert not (teach[13, cam.width - 156][0] > 200)
