import numpy as np
import pytest

from visservo import batch, cli, config, report, simulate
from visservo.config import ConfigError


@pytest.mark.parametrize("over", [[], ["controller.switch=sat", "controller.eps=0.01",
                                       "controller.k2=3", "camera.d=0.4"],
                                  ["reference.kind=figure8", "reference.rate=0.5"]])
def test_batch_equals_single_run(over):
    cfg = config.load("paper", overrides=over)
    settle, finals = batch.run_batch([cfg, cfg.replace(controller={"k1": 20.0})], 12.0)
    res = simulate.simulate(cfg, duration=12.0)
    assert np.allclose(finals[0, :3], res.e[-1], atol=1e-12)
    assert finals[0, 3] == pytest.approx(res["p"][-1], abs=1e-12)
    expect = report.settle_time(res.t, res.e_norm)
    if expect is None:
        assert np.isinf(settle[0])
    else:
        assert settle[0] == pytest.approx(expect, abs=0.011)


def test_sweep_shows_larger_k2_is_slower():
    cfg = config.load("paper")
    xs, ys, settle, names = batch.sweep(cfg, "controller.k1=10:60:3", "controller.k2=1:9:3", 60.0)
    assert names == ("controller.k1", "controller.k2") and settle.shape == (3, 3)
    assert np.all(np.isfinite(settle))
    assert np.all(settle[2] > settle[1])  # k2 = 9 settles later than k2 = 5 at every k1


@pytest.mark.parametrize("axis", ["controller.k1", "controller.k1=1:2", "controller.k1=a:2:3",
                                  "controller.k1=5:1:3", "controller.k1=1:5:1",
                                  "controller.k1=1:nan:4"])
def test_bad_axis(axis):
    with pytest.raises(ConfigError, match="sweep axis"):
        batch.parse_axis(axis)


def test_sweep_cli_and_bad_specs(tmp_path, capsys):
    out = tmp_path / "sw"
    assert cli.main(["sweep", "--x", "controller.k1=5:50:4", "--y", "controller.p0=0:8:3",
                     "--duration", "20", "--out", str(out)]) == 0
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0] == "controller.k1,controller.p0,settle_time" and len(lines) == 13
    assert (out / "sweep.png").stat().st_size > 10_000
    capsys.readouterr()
    for args in (["--x", "controller.k9=1:2:3", "--y", "controller.k2=1:2:3"],
                 ["--x", "controller.k1=1:2:3", "--y", "controller.k1=1:2:3"],
                 ["--x", "controller.k1=-1:2:3", "--y", "controller.k2=1:2:3"],
                 ["--preset", "figure8", "--x", "controller.k1=1:2:3", "--y", "controller.k2=1:2:3"]):
        assert cli.main(["sweep", *args, "--duration", "1", "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("visservo: error:") and len(err.strip().splitlines()) == 1
