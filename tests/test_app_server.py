"""The viser app without a browser: start/stop, publishing, GUI -> simulation, bad values."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from app_helpers import free_port, running_demo, wait_for

from app.server import serve_main
from visservo import config


@pytest.fixture
def demo():
    with running_demo() as d:
        yield d


def _port_is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_start_and_stop_frees_the_port_and_threads():
    from app.demo import Demo

    before = set(threading.enumerate())
    port = free_port()
    d = Demo(config.load("figure8"), port=port)
    d.start()
    assert d.port == port and not _port_is_free(port)
    t0 = time.perf_counter()
    d.stop()
    assert time.perf_counter() - t0 < 2.0
    assert wait_for(lambda: _port_is_free(port), timeout=2.0)
    assert wait_for(lambda: not (set(threading.enumerate()) - before), timeout=3.0), \
        [t.name for t in set(threading.enumerate()) - before]


def test_headless_publishes_and_sim_time_follows_wall_time(demo):
    time.sleep(2.0)
    s = demo.stats.summary(demo.sim.sim_time_played, demo.sim.speed)
    assert s["scene_fps"] > 20 and s["images_per_s"] > 10
    assert demo.stats.scene_frames > 0 and demo.stats.images > 0 and demo.stats.plots > 0
    assert s["sim_over_wall"] == pytest.approx(1.0, abs=0.15)


def test_simulation_speed_scales_sim_time(demo):
    demo.gui.speed.value = "×4"
    t_sim0, t0 = demo.sim.snapshot.t, time.perf_counter()
    time.sleep(1.0)
    rate = (demo.sim.snapshot.t - t_sim0) / (time.perf_counter() - t0)
    assert rate == pytest.approx(4.0, rel=0.2)


def test_gui_change_reaches_the_simulation_within_a_frame(demo):
    assert demo.sim.config.controller.k1 != 7.5
    demo.gui.k1.value = 7.5  # runs on_update in this thread, like a browser change
    assert wait_for(lambda: demo.sim.config.controller.k1 == 7.5, timeout=1 / 30 + 0.02)
    demo.gui.d.value = 0.5
    assert wait_for(lambda: demo.sim.config.camera.d == 0.5, timeout=0.1)


def test_bad_value_is_rejected_with_a_message_and_the_server_survives(demo):
    eps = demo.sim.config.controller.eps
    demo.gui.eps.value = -1.0
    assert "controller.eps" in demo.message and "must be" in demo.message
    assert demo.gui.eps.value == eps  # reverted to the value in force
    assert "controller.eps" in demo.gui.status.content
    assert demo.sim.config.controller.eps == eps
    t = demo.sim.snapshot.t
    assert wait_for(lambda: demo.sim.snapshot.t > t + 0.1, timeout=2.0)  # still running


def test_reset_and_p0_restart(demo):
    assert wait_for(lambda: demo.sim.snapshot.t > 0.5, timeout=5.0)
    demo.gui.p0.value = 1.5
    assert wait_for(lambda: demo.sim.snapshot.t < 0.3, timeout=1.0)
    assert demo.sim.config.controller.p0 == 1.5
    assert wait_for(lambda: demo.sim.snapshot.t > 0.5, timeout=5.0)
    demo._on_button("reset")
    assert wait_for(lambda: demo.sim.snapshot.t < 0.3, timeout=1.0)


def test_preset_switch_restarts_and_updates_controls(demo):
    demo.gui.preset.value = "circle"
    assert wait_for(lambda: demo.sim.config.reference.kind == "circle", timeout=1.0)
    assert demo.gui.k1.value == config.load("circle").controller.k1


def test_divergence_pauses_and_says_why(demo):
    from visservo.simulate import Stepper

    def explode(self, duration):  # what a diverged run reports
        rows, _ = Stepper.advance(self, duration)
        return rows, "diverged"

    demo.sim._stepper.advance = explode.__get__(demo.sim._stepper)
    assert wait_for(lambda: demo.sim.snapshot.status == "diverged", timeout=2.0)
    assert not demo.sim.snapshot.playing
    assert wait_for(lambda: "diverged" in demo.gui.status.content, timeout=2.0)
    demo._on_button("reset")
    assert wait_for(lambda: demo.sim.snapshot.status == "ok" and demo.sim.snapshot.playing,
                    timeout=2.0)


def test_paper_preset_is_refused_with_a_config_error():
    args = argparse.Namespace(preset="paper", config=None, overrides=[], host="127.0.0.1",
                              port=free_port(), headless=True, duration="1")
    with pytest.raises(config.ConfigError, match="physical"):
        serve_main(args)


def test_cli_headless_prints_stats_and_stops_on_sigterm():
    port = free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "visservo.cli", "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if "serving on" in line:
                break
        assert f"http://127.0.0.1:{port}" in "".join(lines)
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
        assert time.perf_counter() - t0 < 2.0
        assert "stopped" in proc.stdout.read()
    finally:
        proc.kill()


def test_serve_prints_an_ipv6_url_with_brackets_and_where_recordings_go(tmp_path):
    import socket

    try:
        socket.socket(socket.AF_INET6).bind(("::1", 0))
    except OSError:
        pytest.skip("no IPv6 loopback here")
    out = tmp_path / "recordings"
    r = subprocess.run([sys.executable, "-m", "visservo.cli", "serve", "--host", "::1",
                        "--port", str(free_port()), "--headless", "--duration", "0.5",
                        "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "serving on http://[::1]:" in r.stdout
    assert f"saved in {out}" in r.stdout and out.is_dir()


def test_serve_out_must_be_a_folder(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    r = subprocess.run([sys.executable, "-m", "visservo.cli", "serve", "--headless",
                        "--duration", "0.5", "--port", str(free_port()), "--out", str(f)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "not a folder" in r.stderr
