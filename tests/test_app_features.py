"""The app's vision, assumption and export controls, driven from Python as viser would."""

from __future__ import annotations

import contextlib
from types import SimpleNamespace

import pytest
from app_helpers import DownloadClient, free_port, running_demo, wait_for

from visservo import config


@pytest.fixture
def demo():
    with running_demo() as d:
        yield d


def test_vision_needs_a_frame_rate_then_runs_and_shows_what_it_saw(demo):
    g = demo.gui
    g.control_rate.value = "continuous"
    assert wait_for(lambda: demo.sim.config.sim.control_rate == 0.0, timeout=3)
    g.measurement.value = "vision"
    assert "vision.measurement" in demo.message and g.measurement.value == "truth"
    g.control_rate.value = "30 Hz"
    g.measurement.value = "vision"
    assert wait_for(lambda: demo.sim.config.vision.measurement == "vision", timeout=3)
    assert wait_for(lambda: demo.sim.snapshot.seen_px is not None, timeout=5)
    g.pixel_noise.value = 1.5
    g.quantize.value = True
    assert wait_for(lambda: demo.sim.config.vision.pixel_noise == 1.5
                    and demo.sim.config.vision.quantize, timeout=3)
    assert wait_for(lambda: "ε > d·Vd·T" in g.eps_bound.content, timeout=3)


@contextlib.contextmanager
def _demo_with(cfg):
    from app.demo import Demo

    d = Demo(cfg, port=free_port())
    d.start()
    try:
        yield d
    finally:
        d.stop()


def test_robot_out_of_view_is_said_in_the_gui():
    cfg = config.load("figure8", overrides=["vision.measurement=vision",
                                            "sim.control_rate=30", "robot.x=2.0",
                                            "robot.y=1.5"])
    with _demo_with(cfg) as d:
        assert wait_for(lambda: d.sim.snapshot.lost, timeout=5)
        assert wait_for(lambda: "robot out of view" in d.gui.status.content, timeout=3)
        d.gui.d.value = 0.2  # raise the camera: the robot comes into view
        assert wait_for(lambda: not d.sim.snapshot.lost, timeout=5)


def test_assumption_controls_reach_the_simulation(demo):
    g = demo.gui
    g.theta0_error.value = -0.2
    g.alpha_ratio.value = 1.2
    g.d_amplitude.value = 0.3
    g.on_origin.value = True
    g.oc1.value = 0.2
    assert wait_for(lambda: (demo.sim.config.camera.oc1 == 0.2
                             and demo.sim.config.controller.theta0_hat_error == -0.2
                             and demo.sim.config.camera.alpha_ratio == 1.2
                             and demo.sim.config.camera.d_amplitude == 0.3
                             and demo.sim.config.reference.on_image_origin), timeout=3)
    from app.gui import ASSUMPTIONS_NOTE

    assert "Assumption 2" in ASSUMPTIONS_NOTE and "θ0 **known**" in ASSUMPTIONS_NOTE


def test_exports_download_to_the_browser_and_the_settings_round_trip(demo, tmp_path):
    client = DownloadClient()
    event = SimpleNamespace(client=client)
    demo.gui.k1.value = 4.2
    assert wait_for(lambda: demo.cfg.controller.k1 == 4.2, timeout=3)
    demo._download_toml(event)
    path = tmp_path / "s.toml"
    path.write_bytes(client.files["visservo_settings.toml"])
    assert config.load(config_file=path) == demo.cfg
    assert wait_for(lambda: demo._drawn.get("last_image") is not None, timeout=5)
    demo._download_png(event)
    assert client.files["visservo_camera.png"][:8] == b"\x89PNG\r\n\x1a\n"
    assert wait_for(lambda: len(demo.sim.history()) > 10, timeout=10)
    demo._download_csv(event)
    lines = client.files["visservo_run.csv"].decode().splitlines()
    assert lines[0].startswith("t,X,Y,theta") and len(lines) > 10


def test_guard_takes_booleans_for_checkboxes_only(demo):
    from app.guard import check

    assert check(demo.gui.quantize, True) == (True, True, "")
    ok, _, reason = check(demo.gui.quantize, "yes")
    assert not ok and "true or false" in reason


def test_gain_map_in_the_background_while_the_run_goes_on(demo):
    from app.gainmap import GRID, error_system_of

    twin = error_system_of(demo.cfg)
    first = simulate_first_row(demo.cfg)
    assert twin.sim.mode == "error"
    assert (twin.robot.e1, twin.robot.e2, twin.robot.e3) == pytest.approx(first, abs=1e-12)
    t0 = demo.sim.snapshot.t
    demo._on_map(None)
    assert demo.gainmap.busy or demo.gainmap.image is not None
    assert "already" in demo.gainmap.start(demo.cfg, "k1", "k2") or demo.gainmap.image is not None
    assert wait_for(lambda: demo.gainmap.image is not None, timeout=90)
    assert demo.sim.snapshot.t > t0 + 0.5  # the live run kept going
    assert demo.gainmap.image.shape[2] == 3 and f"{GRID * GRID} runs" in demo.gainmap.progress
    assert wait_for(lambda: "never settle" in demo.gui.map_status.content, timeout=5)
    assert "different axes" in demo.gainmap.start(demo.cfg, "k1", "k1")


def simulate_first_row(cfg):
    from visservo import simulate

    res = simulate.simulate(cfg, duration=0.0)
    return tuple(res.e[0])


def test_baselines_run_beside_the_paper_law_and_are_plotted(demo):
    import numpy as np

    demo.gui.compare.value = True
    assert wait_for(lambda: set(demo.sim.snapshot.companions or {}) == {"kanayama", "adaptive"},
                    timeout=10)
    assert all(f.visible for f in demo.scene.baselines.values())
    demo.gui.d_hat_scale.value = 1.5
    assert wait_for(lambda: demo.sim._companions["kanayama"].cfg.controller.d_hat_scale == 1.5,
                    timeout=3)
    assert demo.sim._companions["kanayama"].cfg.controller.kind == "kanayama"

    def plotted() -> bool:
        t, paper, kan, ada = demo.gui.plot_dist.data
        return len(t) > 20 and np.isfinite(kan[-5:]).all() and np.isfinite(ada[-5:]).all()

    assert wait_for(plotted, timeout=15)
    # the baselines move: their poses differ from the paper law's robot
    rows = demo.sim.snapshot.companions
    assert abs(rows["kanayama"][1] - demo.sim.snapshot.row[1]) > 1e-6
    demo.gui.compare.value = False
    assert wait_for(lambda: not demo.sim.snapshot.companions, timeout=5)


def test_the_3d_camera_follows_d_of_t(demo):
    demo.gui.d_amplitude.value = 0.3
    demo.gui.d_period.value = 4.0
    assert wait_for(lambda: demo.sim.config.camera.d_amplitude == 0.3, timeout=5)
    assert wait_for(lambda: demo.scene.frustum is not None, timeout=5)
    d = demo.cfg.camera.d
    heights = set()
    for _ in range(20):
        heights.add(round(float(demo.scene.frustum.position[2]), 3))
        wait_for(lambda: False, timeout=0.15)
    assert len(heights) > 5  # it moves...
    lo, hi = 1 / (d * 1.3), 1 / (d * 0.7)
    assert all(lo - 1e-3 <= h <= hi + 1e-3 for h in heights)  # ...between 1/d(1 ± a)
    assert max(heights) - min(heights) > 0.3 * (hi - lo)
