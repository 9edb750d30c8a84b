import json
from pathlib import Path

import numpy as np
import pytest

from visservo import cli, config, recording, simulate
from visservo.config import ConfigError

ASSET = Path(__file__).resolve().parents[1] / "assets" / "teach_two_loops.csv"
DRIVE = "0.3,0.6,10.47;0.3,-0.6,10.47"


def _teach(tmp_path, *extra):
    path = tmp_path / "rec.csv"
    code = cli.main(["teach", "--drive", DRIVE, "--set", "robot.x=0", "--set", "robot.y=0",
                     "--set", "robot.theta=0", "--set", "sim.control_rate=30", *extra,
                     "--out", str(path)])
    assert code == 0
    return path


def test_recording_made_headlessly_and_replayed_converges(tmp_path):
    path = _teach(tmp_path, "--set", "vision.pixel_noise=0.5")
    rec = recording.load_recording(path)
    assert rec.t.size == pytest.approx(2 * 10.47 * 30, abs=3)
    cfg = config.load("figure8", overrides=["reference.kind=recorded",
                                            f"reference.file={str(path)!r}",
                                            "robot.x=-0.4", "robot.y=0.3"])
    res = simulate.simulate(cfg, duration=21.0)
    dist = np.hypot(res["X"] - res["Xd"], res["Y"] - res["Yd"])
    assert dist[0] > 0.4 and dist[res.t > 18].max() < 0.05


def test_replay_gives_the_controller_the_recorded_turn_rate(tmp_path):
    rec = recording.load_recording(_teach(tmp_path))
    cam = config.load("figure8").camera
    table = np.array(recording.reference_table(rec, cam)[2:]).reshape(-1, 5)
    h = recording.reference_table(rec, cam)[1]
    s = np.arange(len(table)) * h
    inner = (s > 1.0) & (s < 9.5)
    assert np.allclose(table[inner, 4], 0.6, atol=0.02)  # omega_d from the recorded theta
    assert np.allclose(table[inner, 3], 0.3, atol=0.02)  # and the world speed
    assert recording.max_speed(recording.reference_table(rec, cam)) < 0.35


def test_shipped_recording_replays(tmp_path):
    out = tmp_path / "rep"
    assert cli.main(["run", "--preset", "figure8", "--reference", str(ASSET), "--duration",
                     "10", "--no-figures", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["reference"]["kind"] == "recorded"
    assert s["assumption1_holds"] and 0.3 < s["reference_max_nud"] < 0.5  # 0.3 m/s + noise


def test_save_load_round_trip(tmp_path):
    rec = recording.Recording(np.linspace(0, 1, 10), np.linspace(0.1, 0.2, 10),
                              np.full(10, 0.3), np.linspace(0, 0.5, 10))
    recording.save_recording(tmp_path / "r.csv", rec, "note")
    back = recording.load_recording(tmp_path / "r.csv")
    for a in ("t", "m1", "m2", "theta"):
        assert np.allclose(getattr(back, a), getattr(rec, a))


GOOD_ROWS = "\n".join(f"{0.1 * i},{0.5 + 0.01 * i},0.4,{0.02 * i}" for i in range(10))


@pytest.mark.parametrize("text, match", [
    ("", "empty"),
    ("# only a comment\n", "empty"),
    ("t,u,v,theta\n" + GOOD_ROWS, "header lacks m1, m2"),
    ("t,m1,m2,theta\n" + GOOD_ROWS + "\n1.0,0.5", "truncated"),
    ("t,m1,m2,theta\n" + GOOD_ROWS.replace("0.30000000000000004,", "0.1,"), "does not increase"),
    ("t,m1,m2,theta\n" + GOOD_ROWS + "\n5,abc,0.4,0", "non-number"),
    ("t,m1,m2,theta\n" + GOOD_ROWS + "\n5,nan,0.4,0", "NaN or inf"),
    ("t,m1,m2,theta\n0,0.5,0.4,0\n0.1,0.5,0.4,0", "at least 8"),
])
def test_bad_recordings(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        recording.load_recording(path)


def test_bad_recording_from_the_cli_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("t,m1,m2,theta\n0,1,2,3\n")
    assert cli.main(["run", "--reference", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and len(err.strip().splitlines()) == 1
    assert cli.main(["run", "--reference", str(tmp_path / "none.csv"),
                     "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["teach", "--drive", "0.3,abc", "--out", str(tmp_path / "r.csv")]) == 2
    assert cli.main(["teach", "--drive", "3,0,5", "--set", "robot.x=50",
                     "--out", str(tmp_path / "r.csv")]) == 2
    assert "field of view" in capsys.readouterr().err


def test_exported_config_round_trips_and_video(tmp_path):
    out = tmp_path / "a"
    assert cli.main(["run", "--preset", "figure8", "--set", "camera.d=0.3", "--set",
                     "vision.quantize=true", "--duration", "4", "--video", "--no-figures",
                     "--out", str(out)]) == 0
    again = tmp_path / "b"
    assert cli.main(["run", "--config", str(out / "config.toml"), "--no-figures",
                     "--out", str(again)]) == 0
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((again / "summary.json").read_text())
    assert a["config"] == b["config"] and a["final_e"] == b["final_e"]
    import cv2

    cap = cv2.VideoCapture(str(out / "camera.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == pytest.approx(100, abs=2)
    assert int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 640


def _frames(statuses, rate=30.0):
    """Fake frame_sink entries (t, status, m1, m2, theta) with m1 = t."""
    return [(k / rate, s, k / rate, 0.5, 0.1 * k) for k, s in enumerate(statuses)]


def test_recording_from_frames_keeps_the_longest_stretch_in_view():
    seen, lost = 1, 2  # loop.MEAS_MEASURED, loop.MEAS_LOST
    frames = _frames([seen] * 10 + [lost] * 5 + [seen] * 20 + [lost] * 3)
    rec, note = recording.recording_from_frames(frames)
    assert len(rec.t) == 20 and rec.t[0] == 0.0
    assert rec.m1[0] == pytest.approx(15 / 30.0)  # the second stretch, not a jump across
    assert rec.theta[0] == pytest.approx(1.5)
    assert "out of view in 8 of 38 frames" in note
    rec, note = recording.recording_from_frames(_frames([seen] * 12))
    assert len(rec.t) == 12 and note == ""


def test_recording_from_frames_needs_enough_frames_in_a_row():
    frames = _frames([1, 1, 1, 2] * 5)
    with pytest.raises(ConfigError, match="at most 3 in a row"):
        recording.recording_from_frames(frames)
    with pytest.raises(ConfigError, match="in 0 frames"):
        recording.recording_from_frames([])


def test_parse_recording_names_its_source():
    with pytest.raises(ConfigError, match=r"^uploaded x\.csv: header lacks theta"):
        recording.parse_recording("t,m1,m2\n0,1,2\n", "uploaded x.csv")
    rec = recording.Recording(*(np.arange(10.0) * f for f in (0.1, 0.01, 0.02, 0.03)))
    back = recording.parse_recording(recording.recording_text(rec, "a note"))
    assert np.allclose(back.theta, rec.theta) and np.allclose(back.t, rec.t)


def test_headless_teach_out_of_view_keeps_the_longest_stretch(tmp_path, capsys):
    """Straight out of the view and back: the recording does not jump across the gap."""
    out = tmp_path / "r.csv"
    code = cli.main(["teach", "--drive", "0.5,0,6;0,3.14159,1;0.5,0,6", "--set", "robot.x=0",
                     "--set", "robot.y=0", "--set", "sim.control_rate=30", "--out", str(out)])
    assert code == 0
    said = capsys.readouterr().out
    assert "kept the longest stretch in view" in said
    rec = recording.load_recording(out)
    step = np.hypot(np.diff(rec.m1), np.diff(rec.m2))
    assert step.max() < 5 * np.median(step)  # no jump
