import json

import numpy as np
import pytest

from visservo import cli, compare, config, simulate
from visservo.controllers import adaptive_lyapunov


def _last10_distance(cfg):
    res = simulate.simulate(cfg, duration=60.0)
    return compare.world_distance(res)[res.t > 50.0].mean()


def test_kanayama_converges_calibrated_and_degrades_with_a_wrong_d_hat():
    base = config.load("figure8", overrides=["controller.kind=kanayama"])
    calibrated = _last10_distance(base)
    assert calibrated < 0.005
    for scale in (0.6, 1.5):
        wrong = _last10_distance(base.replace(controller={"d_hat_scale": scale}))
        assert wrong > 0.01 and wrong > 5 * calibrated


def test_adaptive_converges_and_learns_the_depth():
    cfg = config.load("figure8", overrides=["controller.kind=adaptive"])
    res = simulate.simulate(cfg, duration=60.0)
    assert compare.world_distance(res)[res.t > 50.0].max() < 0.02
    assert res["p"][-1] == pytest.approx(1 / cfg.camera.d, rel=0.05)  # z0 = theta_hat


def test_adaptive_lyapunov_non_increasing():
    cfg = config.load("figure8", overrides=["controller.kind=adaptive", "sim.mode=error",
                                            "sim.control_rate=0", "controller.v_max=0",
                                            "controller.omega_max=0", "robot.e1=0.3",
                                            "robot.e2=-0.4", "robot.e3=0.5"])
    res = simulate.simulate(cfg, duration=30.0)
    V = adaptive_lyapunov(res["e1"], res["e2"], res["e3"], res["p"], cfg.camera.d,
                          cfg.controller.gamma)
    assert V[-1] < 0.1 * V[0]
    assert np.max(np.diff(V)) < 1e-9


def test_compare_cli(tmp_path):
    out = tmp_path / "cmp"
    code = cli.main(["compare", "--duration", "20", "--set", "controller.d_hat_scale=1.5",
                     "--out", str(out)])
    assert code == 0
    header = (out / "compare.csv").read_text().splitlines()[0].split(",")
    for law in compare.LAWS:
        assert f"e_norm_{law}" in header and f"distance_{law}" in header
    s = json.loads((out / "summary.json").read_text())
    assert set(compare.LAWS) <= set(s) and s["config"]["controller"]["d_hat_scale"] == 1.5
    for fig in ("compare_errors", "compare_world", "adaptive_estimate"):
        assert (out / f"{fig}.png").stat().st_size > 10_000


def test_compare_bad_law(tmp_path, capsys):
    assert cli.main(["compare", "--controllers", "paper,pid", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--controllers" in err and "kanayama" in err
