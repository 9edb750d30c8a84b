"""Teach and repeat in the web app (§2.2), driven from Python as viser would."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from app_helpers import DownloadClient, free_port, wait_for
from viser import UploadedFile

from app.sim_thread import COL
from visservo import config, recording
from visservo.camera import image_to_world


@pytest.fixture
def demo(tmp_path):
    from app.demo import Demo

    d = Demo(config.load("figure8"), port=free_port(), out_dir=tmp_path / "out")
    d.start()
    d.gui.speed.value = "×8"
    try:
        yield d
    finally:
        d.stop()


def _press(demo, button):
    demo._on_record(SimpleNamespace(target=button))


def _sim_seconds(demo, seconds, timeout=20.0):
    t0 = demo.sim.snapshot.t
    assert wait_for(lambda: demo.sim.snapshot.t - t0 >= seconds, timeout)


def test_drive_record_and_repeat(demo, tmp_path):
    g = demo.gui
    demo._on_button("reset")  # teach from the preset's start, where repeat starts too
    g.teach.value = True
    assert wait_for(lambda: demo.sim.snapshot.teach is not None, 5)
    for action in ["faster"] * 3 + ["right"] * 3:  # what W W W D D D do
        demo._pendant(action)
    assert (g.drive_v.value, g.drive_omega.value) == (0.15, -0.75)
    assert wait_for(lambda: demo.sim.snapshot.teach.nu == 0.15, 5)
    _press(demo, g.record)
    assert wait_for(lambda: demo.sim.snapshot.teach.recording, 5)
    _sim_seconds(demo, 20.0)
    _press(demo, g.stop_record)
    assert wait_for(lambda: demo.recording is not None, 5), demo.message
    rec, path = demo.recording
    assert path.parent == tmp_path / "out" and path.name.startswith("teach-")
    saved = recording.load_recording(path)
    assert np.allclose(saved.m1, rec.m1) and saved.duration >= 19.5
    # an independent check of what was recorded: back on the floor, the marker ran a
    # circle of radius v/|omega| = 0.2 m (vision noise is off in the preset)
    X, Y = image_to_world(demo.cfg.camera, saved.m1, saved.m2)
    A = np.column_stack([2 * X, 2 * Y, np.ones_like(X)])
    cx, cy, c = np.linalg.lstsq(A, X ** 2 + Y ** 2, rcond=None)[0]
    assert np.sqrt(c + cx ** 2 + cy ** 2) == pytest.approx(0.2, abs=2e-3)
    assert demo.recording_vd_needed() == pytest.approx(0.15, abs=0.01)

    client = DownloadClient()
    demo._download_recording(SimpleNamespace(client=client))
    assert client.files[path.name].decode() == path.read_text()

    demo._on_repeat(None)
    assert wait_for(lambda: demo.sim.snapshot.teach is None and
                    demo.sim.snapshot.cfg.reference.kind == "recorded", 5)
    assert "Assumption 1 holds" in demo.message and not g.teach.value
    assert (g.drive_v.value, g.drive_omega.value) == (0.0, 0.0)
    _sim_seconds(demo, 18.0)
    h = demo.sim.history()
    dist = np.hypot(h[:, COL["X"]] - h[:, COL["Xd"]], h[:, COL["Y"]] - h[:, COL["Yd"]])
    assert dist[-100:].max() < 0.03, dist[::100].round(3)  # the last second


def test_the_pendant_needs_teach_mode_and_stays_in_its_range(demo):
    demo._pendant("faster")
    assert demo.gui.drive_v.value == 0.0 and "teach mode" in demo.message
    demo.gui.teach.value = True
    for _ in range(30):
        demo._pendant("faster")
        demo._pendant("left")
    assert (demo.gui.drive_v.value, demo.gui.drive_omega.value) == (0.5, 2.0)
    demo._pendant("stop")
    assert (demo.gui.drive_v.value, demo.gui.drive_omega.value) == (0.0, 0.0)
    assert wait_for(lambda: demo.sim.snapshot.teach is not None and
                    demo.sim.snapshot.teach.nu == 0.0, 5)
    demo.gui.teach.value = False
    assert wait_for(lambda: demo.sim.snapshot.teach is None, 5)


def test_a_recording_out_of_view_is_not_kept(demo):
    demo.gui.teach.value = True
    _press(demo, demo.gui.record)
    demo._set_pendant(-0.5, 0.0)  # straight out of the top-left corner
    _sim_seconds(demo, 8.0)
    _press(demo, demo.gui.stop_record)
    assert wait_for(lambda: "kept the longest stretch" in demo.message
                    or "not saved" in demo.message, 5), demo.message


GOOD = "t,m1,m2,theta\n" + "".join(f"{k / 30},{0.3 + k / 300},0.5,0\n" for k in range(40))


@pytest.mark.parametrize("name, content, match", [
    ("a.csv", b"", "empty"),
    ("b.csv", b"t,m1,m2\n0,1,2\n", "header lacks theta"),
    ("c.csv", GOOD.encode()[:-30], "truncated"),
    ("d.csv", b"\xff\xfe\x00binary", "not UTF-8"),
    ("e.csv", b"x" * (5 << 20), "at most 4 MB"),
    ("f.csv", ("t,m1,m2,theta\n" + "0,1,1,0\n" * 10).encode(), "time does not increase"),
])
def test_bad_uploads_get_one_line(demo, name, content, match):
    demo._on_upload(SimpleNamespace(target=SimpleNamespace(value=UploadedFile(name, content))))
    assert demo.message.startswith("rejected:") and match in demo.message
    assert "\n" not in demo.message and demo.recording is None


def test_an_upload_is_saved_under_a_name_the_server_chooses(demo, tmp_path):
    hostile = "../../../../tmp/evil\n.csv"
    demo._on_upload(SimpleNamespace(target=SimpleNamespace(
        value=UploadedFile(hostile, GOOD.encode()))))
    assert demo.recording is not None, demo.message
    _, path = demo.recording
    assert path.parent == tmp_path / "out" and path.name.startswith("loaded-")
    assert list((tmp_path / "out").iterdir()) == [path]
    assert "\n" not in demo.message
    assert recording.load_recording(path).duration == pytest.approx(39 / 30)


def test_exports_summary_video_and_figures(demo):
    import io
    import json
    import zipfile

    assert wait_for(lambda: demo.sim.snapshot.t > 3.0, 10)
    client = DownloadClient()
    event = SimpleNamespace(client=client)
    demo._download_json(event)
    s = json.loads(client.files["visservo_summary.json"])
    assert s["status"] == "ok" and s["config"]["controller"]["k1"] == demo.cfg.controller.k1
    assert s["duration"] > 3.0 and "final_world_distance" in s
    demo._download_video(event)
    mp4 = client.files["visservo_camera.mp4"]
    assert mp4[4:8] == b"ftyp" and len(mp4) > 10_000
    demo._download_figures(event)
    names = zipfile.ZipFile(io.BytesIO(client.files["visservo_figures.zip"])).namelist()
    assert "errors.png" in names and len(names) >= 3


def test_teaching_goes_on_through_a_reset_with_the_pendant_in_force(demo):
    demo.gui.teach.value = True
    demo._set_pendant(0.2, 0.5)
    assert wait_for(lambda: demo.sim.snapshot.teach is not None and
                    demo.sim.snapshot.teach.nu == 0.2, 5)
    demo._on_button("reset")
    assert wait_for(lambda: demo.sim.snapshot.t < 0.5, 5)
    snap = demo.sim.snapshot
    assert snap.teach is not None and (snap.teach.nu, snap.teach.omega) == (0.2, 0.5)
    assert snap.cfg.vision.measurement == "vision" and demo.cfg.vision.measurement == "truth"


def test_heavy_exports_run_one_at_a_time(demo):
    import threading

    assert wait_for(lambda: len(demo.sim.history()) > 100, 10)
    clients = [DownloadClient() for _ in range(4)]
    threads = [threading.Thread(target=demo._download_figures,
                                args=(SimpleNamespace(client=c),)) for c in clients]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    done = [c for c in clients if c.files]
    assert 1 <= len(done) < 4  # the others were told to try again, nothing crashed
    demo._download_figures(SimpleNamespace(client=clients[0]))
    assert "visservo_figures.zip" in clients[0].files
