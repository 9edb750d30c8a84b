import csv
import json
import subprocess
import sys

import pytest

from visservo import cli


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "visservo.cli", *args],
                          capture_output=True, text=True, timeout=120)


def test_run_physical_writes_files_and_columns(tmp_path):
    out = tmp_path / "fig8"
    r = run_cli("run", "--preset", "figure8", "--duration", "20", "--set", "camera.d=0.3",
                "--out", str(out))
    assert r.returncode == 0, r.stderr
    with open(out / "run.csv") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    for col in ("t", "e1", "e2", "e3", "p", "v", "omega", "V", "X", "Y", "theta",
                "Xd", "Yd", "thetad"):
        assert col in header
    t = [float(r[0]) for r in rows[1:]]
    assert max(b - a for a, b in zip(t, t[1:], strict=False)) <= 0.01 + 1e-12
    assert t[-1] == pytest.approx(20.0, abs=0.02)
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["camera"]["d"] == 0.3
    assert set(s["config"]) == {"camera", "controller", "reference", "robot", "sim", "vision"}
    assert s["final_world_distance"] < 0.1
    assert "final_heading_error" in s and "settle_time" in s
    for fig in ("errors", "inputs", "lyapunov", "world", "image"):
        assert (out / f"{fig}.png").stat().st_size > 10_000


def test_run_paper_error_mode(tmp_path):
    assert cli.main(["run", "--preset", "paper", "--out", str(tmp_path), "--no-figures"]) == 0
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert "X" not in header and "e1" in header
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["config"]["controller"]["k1"] == 54.0
    assert "final_world_distance" not in s


def test_presets_and_help(capsys):
    assert cli.main(["presets"]) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "figure8" in out and "circle" in out
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("--preset", "--config", "--set", "--duration", "--out", "camera.d",
                 "controller.Vd"):
        assert word in text


@pytest.mark.parametrize("args, key", [
    (["--set", "camera.d=-1"], "camera.d"),
    (["--set", "camera.d=nan"], "camera.d"),
    (["--set", "camera.theta0=inf"], "camera.theta0"),
    (["--duration", "-3"], "sim.duration"),
    (["--duration", "abc"], "sim.duration"),
    (["--set", "bogus.k=1"], "bogus"),
    (["--set", "camera.bogus=1"], "camera.bogus"),
    (["--set", "controller.k2=fast"], "controller.k2"),
    (["--preset", "nope"], "nope"),
    (["--config", "/nonexistent/c.toml"], "/nonexistent/c.toml"),
])
def test_bad_input_exits_2_naming_the_key(tmp_path, capsys, args, key):
    code = cli.main(["run", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert key in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_malformed_config_file_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\nd = = 3\n")
    r = run_cli("run", "--config", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "malformed TOML" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_unknown_option_exits_2():
    r = run_cli("run", "--frobnicate")
    assert r.returncode == 2 and "Traceback" not in r.stderr
