"""Breaking the paper's assumptions one at a time: the library shows what happens."""

import numpy as np

from visservo import config, report, simulate


def _tail_distance(res, seconds=10.0):
    last = res.t > res.t[-1] - seconds
    return np.hypot(res["X"] - res["Xd"], res["Y"] - res["Yd"])[last].mean()


def test_time_varying_depth_still_converges():
    """V-dot <= -d k1 e1^2 - k2 p^2 holds for any d(t) > 0: a camera moving +-30 %."""
    cfg = config.load("figure8", overrides=["camera.d_amplitude=0.3", "camera.d_period=8"])
    res = simulate.simulate(cfg)
    assert _tail_distance(res) < 0.03
    # the image really breathes: the image-plane speed of the reference follows d(t)
    ratio = res["m1"] - cfg.camera.oc1
    assert np.ptp(ratio) > 0


def test_theta0_error_sign_matters_on_a_circle():
    """omega_d > 0 on the circle: delta > 0 is tolerated, delta < 0 degrades tracking."""
    base = _tail_distance(simulate.simulate(config.load("circle")))
    plus = _tail_distance(simulate.simulate(
        config.load("circle", overrides=["controller.theta0_hat_error=0.3"])))
    minus = _tail_distance(simulate.simulate(
        config.load("circle", overrides=["controller.theta0_hat_error=-0.3"])))
    assert plus < 0.03 and minus > 2 * max(plus, base)


def test_circle_on_the_image_origin_breaks_assumption_2():
    cfg = config.load("circle", overrides=["reference.on_image_origin=true",
                                           "sim.duration=100"])
    res = simulate.simulate(cfg)
    assert np.ptp(res["xd1"]) < 1e-9  # xd1 constant: its derivative tends to 0
    tail = res.t > 90
    assert np.abs(res["e1"][tail]).max() < 1e-2 and np.abs(res["p"][tail]).max() < 1e-2
    assert np.abs(res["e2"][tail]).min() > 0.1  # e2 freezes away from zero
    assert np.ptp(res["e2"][tail]) < 0.01


def test_vd_below_the_reference_speed_breaks_assumption_1():
    good = simulate.simulate(config.load("figure8"))
    bad = simulate.simulate(config.load("figure8", overrides=["controller.Vd=0.3"]))
    assert report.summary(good)["assumption1_holds"]
    s = report.summary(bad)
    assert not s["assumption1_holds"] and s["reference_max_nud"] > 0.6
    assert _tail_distance(bad) > 5 * _tail_distance(good)


def test_unequal_scale_factors_run_and_are_reported():
    res = simulate.simulate(config.load("figure8", overrides=["camera.alpha_ratio=1.3"]))
    assert res.status == "ok" and res.config.camera.alpha2 == res.config.camera.d * 1.3
