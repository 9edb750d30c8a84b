import json

import numpy as np
import pytest

from visservo import camera, cli, config, render, report, simulate, vision


def _vision_cfg(*extra):
    return config.load("figure8", overrides=["vision.measurement=vision", "sim.control_rate=30",
                                             "controller.eps=0.006", *extra])


def test_detection_is_subpixel_on_clean_frames():
    cam = config.load("figure8").camera
    rng = np.random.default_rng(7)
    r = vision.marker_radius_px(cam)
    errors = []
    for _ in range(300):
        col, row = rng.uniform(r + 2, cam.width - r - 2), rng.uniform(r + 2, cam.height - r - 2)
        X, Y = camera.image_to_world(cam, *camera.pixel_to_image(cam, col, row))
        img = render.camera_frame(cam, float(X), float(Y), rng.uniform(-3.2, 3.2))
        px = vision.detect_marker(img, r, None)
        errors.append(np.hypot(px[0] - col, px[1] - row))
        # tracking from a guess a few pixels off gives the same answer
        px2 = vision.detect_marker(img, r, (col + 6, row - 5))
        assert px2 == pytest.approx(px, abs=1e-9)
    assert max(errors) < 0.3


def test_nothing_found_when_out_of_frame_or_mostly_outside():
    cam = config.load("figure8").camera
    r = vision.marker_radius_px(cam)
    assert vision.detect_marker(render.floor_frame(cam), r) is None
    X, Y = camera.image_to_world(cam, *camera.pixel_to_image(cam, -0.6 * r, 200.0))
    assert vision.detect_marker(render.camera_frame(cam, float(X), float(Y), 0.0), r) is None


def test_figure8_converges_with_vision_at_30hz_and_1px_noise():
    """Residual at 30 Hz, eps = 0.006 (above the bound 0.0045): about 3.4 cm mean, 8 cm
    at most over the last 10 s; the same run from the model's truth gives about 3 cm."""
    res = simulate.simulate(_vision_cfg("vision.pixel_noise=1.0"))
    last = res.t > 50.0
    dist = np.hypot(res["X"] - res["Xd"], res["Y"] - res["Yd"])[last]
    head = np.abs(np.angle(np.exp(1j * (res["theta"] - res["thetad"]))))[last]
    assert dist.mean() < 0.05 and dist.max() < 0.10
    assert np.degrees(head.max()) < 3.0
    truth = simulate.simulate(_vision_cfg("vision.measurement=truth"))
    d_truth = np.hypot(truth["X"] - truth["Xd"], truth["Y"] - truth["Yd"])[truth.t > 50.0]
    assert dist.mean() < 1.5 * d_truth.mean()
    err = np.hypot(res.frames["col"] - res.frames["true_col"],
                   res.frames["row"] - res.frames["true_row"])
    assert np.median(err) == pytest.approx(1.18, abs=0.2)  # 1 px sigma per axis: Rayleigh


def test_out_of_view_stops_and_recovers_when_seen_again():
    cfg = _vision_cfg("robot.x=2.0", "robot.y=1.5", "vision.lost_hold=0.2")
    st = simulate.Stepper(cfg)
    rows, status = st.advance(3.0)
    assert status == "ok" and st.sensor.lost
    moved = np.hypot(rows[-1, 1] - 2.0, rows[-1, 2] - 1.5)
    assert moved < 0.2 * 0.8 + 1e-6  # at most the held command for lost_hold, then stopped
    assert np.allclose(rows[-40:, 1], rows[-1, 1])  # standing still
    st.configure(cfg.replace(camera={"d": 0.2}))  # raise the camera: the robot is in view
    rows, status = st.advance(40.0)
    assert status == "ok" and not st.sensor.lost
    assert np.hypot(rows[-1, 1] - rows[-1, 4], rows[-1, 2] - rows[-1, 5]) < 0.1


def test_leaving_the_view_mid_run_is_reported(tmp_path):
    code = cli.main(["run", "--preset", "figure8", "--set", "vision.measurement=vision",
                     "--set", "sim.control_rate=30", "--set", "camera.d=0.5", "--set",
                     "robot.x=0", "--set", "robot.y=0", "--duration", "20", "--out",
                     str(tmp_path), "--no-figures"])
    assert code == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "ok" and s["robot_out_of_view"] is True
    assert 0 < s["vision_frames_lost"] < s["vision_frames"] and s["first_lost_at"] > 0
    header = (tmp_path / "frames.csv").read_text().splitlines()[0]
    assert header == "t,true_col,true_row,col,row,lost"


def test_same_seed_same_run():
    cfg = _vision_cfg("vision.pixel_noise=1.5", "vision.theta_noise=0.01", "vision.seed=3")
    a, b = (simulate.simulate(cfg, duration=5.0) for _ in range(2))
    assert np.array_equal(a.e, b.e)
    c = simulate.simulate(cfg.replace(vision={"seed": 4}), duration=5.0)
    assert not np.array_equal(a.e, c.e)


def test_latency_and_quantisation_act():
    base = simulate.simulate(_vision_cfg(), duration=3.0)
    late = simulate.simulate(_vision_cfg("vision.latency_frames=2"), duration=3.0)
    quant = simulate.simulate(_vision_cfg("vision.quantize=true"), duration=3.0)
    assert not np.array_equal(base.e, late.e) and not np.array_equal(base.e, quant.e)
    q = quant.frames
    assert np.all(q["col"] == np.round(q["col"]))
    # with two frames of latency, the used centroid is where the robot was two frames ago
    f = late.frames
    assert np.allclose(f["col"][10:], f["true_col"][8:-2], atol=0.3)
    assert not np.allclose(f["col"][10:], f["true_col"][10:], atol=0.3)


def test_sat_eps_stability_bound_in_summary():
    assert vision.stability_bound_eps(1 / 3, 0.8, 3.0, 1 / 30) == pytest.approx(
        (0.8 / 90) / (2 - 1 / 30))
    s = report.summary(simulate.simulate(_vision_cfg("controller.eps=0.003"), duration=1.0))
    assert s["sat_eps_stability_bound"] == pytest.approx(0.00452, abs=1e-5)
    assert s["sat_eps_above_bound"] is False


def test_vision_needs_a_frame_rate():
    with pytest.raises(config.ConfigError, match="vision.measurement"):
        config.load("circle", overrides=["vision.measurement=vision"])
