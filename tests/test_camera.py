import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from visservo import camera, kernels
from visservo.config import CameraConfig


def test_eq1_golden_values():
    cam = CameraConfig(d=0.5, alpha_ratio=2.0, theta0=math.pi / 2, px=1.0, py=2.0, oc1=0.1, oc2=-0.2)
    # R(pi/2) = [[0, 1], [-1, 0]]: ([3, 2] - [1, 2]) = [2, 0] -> [0, -2]; diag(0.5, 1.0)
    m1, m2 = camera.world_to_image(cam, 3.0, 2.0)
    assert (m1, m2) == pytest.approx((0.1, -2.2))
    # a world step along +Y moves +u when theta0 = pi/2 (u axis along world Y)
    m1b, _ = camera.world_to_image(cam, 3.0, 3.0)
    assert m1b - m1 == pytest.approx(0.5)


def test_kernel_matches_array_version():
    cam = CameraConfig(d=0.3, alpha_ratio=1.2, theta0=0.7, px=-0.4, py=0.9, oc1=0.5, oc2=0.3)
    arr = camera.camera_array(cam)
    for X, Y in [(0.0, 0.0), (1.3, -2.0), (-0.5, 4.0)]:
        assert kernels.world_to_image(X, Y, arr) == pytest.approx(camera.world_to_image(cam, X, Y))


@given(st.floats(0.05, 5), st.floats(0.2, 5), st.floats(-3, 3), st.floats(-5, 5), st.floats(-5, 5))
def test_inverse(d, ratio, th0, X, Y):
    cam = CameraConfig(d=d, alpha_ratio=ratio, theta0=th0, px=0.3, py=-0.2, oc1=0.4, oc2=0.1)
    Xb, Yb = camera.image_to_world(cam, *camera.world_to_image(cam, X, Y))
    assert (Xb, Yb) == pytest.approx((X, Y), abs=1e-9)
    col, row = camera.image_to_pixel(cam, *camera.world_to_image(cam, X, Y))
    mb = camera.pixel_to_image(cam, col, row)
    assert mb == pytest.approx(camera.world_to_image(cam, X, Y), abs=1e-9)


def test_image_frame_is_right_handed():
    cam = CameraConfig(d=1 / 3, theta0=0.0, oc1=0.0, oc2=0.0)
    # +v (up in the image) is a smaller pixel row
    _, row_low = camera.image_to_pixel(cam, 0.0, 0.0)
    _, row_high = camera.image_to_pixel(cam, 0.0, 0.1)
    assert row_high < row_low
    # the map world -> pixels preserves orientation seen from above: X right, Y up
    # gives u right, v up (determinant of the world -> m Jacobian is positive)
    m0 = np.array(camera.world_to_image(cam, 0.0, 0.0))
    J = np.column_stack([np.array(camera.world_to_image(cam, 1.0, 0.0)) - m0,
                         np.array(camera.world_to_image(cam, 0.0, 1.0)) - m0])
    assert np.linalg.det(J) > 0


def test_corner_origin_and_pixel_scale():
    oc1, oc2 = camera.corner_origin(640, 480, 60.0)
    cam = CameraConfig(d=1 / 3, oc1=oc1, oc2=oc2)
    assert cam.focal_px == pytest.approx(320 / math.tan(math.radians(30)))
    assert camera.image_to_pixel(cam, 0.0, 0.0) == pytest.approx((0.0, 480.0))
    # a pinhole 3 m up: 1 m on the floor is f/3 pixels
    c0, _ = camera.image_to_pixel(cam, *camera.world_to_image(cam, 0.0, 0.0))
    c1, _ = camera.image_to_pixel(cam, *camera.world_to_image(cam, 1.0, 0.0))
    assert c1 - c0 == pytest.approx(cam.focal_px / 3)


def test_chained_coordinates_geometry():
    # x = d R(theta)(P0 - P): the image origin's floor point seen from the robot, scaled by d
    cam = CameraConfig(d=0.25, theta0=0.4, px=0.2, py=-0.1, oc1=0.3, oc2=0.2)
    P = np.array([0.7, -0.3])
    theta = 1.1
    m = camera.world_to_image(cam, *P)
    x1, x2, x3 = camera.chained_from_image(m[0], m[1], theta, cam.theta0)
    P0 = np.array(camera.image_to_world(cam, 0.0, 0.0))
    c, s = math.cos(theta), math.sin(theta)
    expect = cam.d * np.array([[c, s], [-s, c]]) @ (P0 - P)
    assert (x1, x2) == pytest.approx(tuple(expect))
    assert x3 == pytest.approx(theta - cam.theta0)
    assert kernels.chained(m[0], m[1], theta, cam.theta0) == pytest.approx((x1, x2, x3))
    assert kernels.unchained(x1, x2, x3) == pytest.approx(m)
