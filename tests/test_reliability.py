"""Issue 7, a classroom: load, soak, faults, hostile input, concurrency, shutdown, exposure.

Browsers are played by raw websocket clients speaking viser's protocol (tests/raw_client.py),
so any value can be sent for any control. The soak here lasts ~60 s to keep CI short;
benchmarks/soak.py --minutes 30 is the full-length version.
"""

from __future__ import annotations

import asyncio
import collections
import gc
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from app_helpers import free_port, running_demo, wait_for
from raw_client import RawClient, encode, gui_update

from visservo import config

HERE = Path(__file__).parent
SCENE_TARGET_HZ = 30.0


@pytest.fixture
def demo():
    with running_demo() as d:
        yield d


async def until(cond, timeout: float = 5.0) -> bool:
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if cond():
            return True
        await asyncio.sleep(0.02)
    return bool(cond())


def _uuid(handle) -> str:
    return handle._impl.uuid


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


def _threads_fds() -> tuple[int, int]:
    return len(os.listdir("/proc/self/task")), len(os.listdir("/proc/self/fd"))


def _port_is_free(port: int) -> bool:
    """Nobody listens and a new server can bind it (servers set SO_REUSEADDR, so the
    closed connections' TIME_WAIT does not count)."""
    with socket.socket() as c:
        if c.connect_ex(("127.0.0.1", port)) == 0:
            return False
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _churn(port: int, clients: int, seconds: float, stalled: bool) -> subprocess.Popen:
    """Raw clients in another process, so they do not take the server's GIL."""
    cmd = [sys.executable, str(HERE / "raw_client.py"), str(port), "--clients", str(clients),
           "--seconds", str(seconds)] + (["--stalled"] if stalled else [])
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# -- load -------------------------------------------------------------------------------
def test_30_churning_clients_and_a_stalled_one_keep_the_rate(demo):
    time.sleep(1.0)
    frames0, sim0, t0 = demo.stats.scene_frames, demo.sim.sim_time_played, time.perf_counter()
    proc = _churn(demo.port, 30, 15.0, stalled=True)
    out, err = proc.communicate(timeout=60)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, err[-2000:]
    r = json.loads(out)
    fps = (demo.stats.scene_frames - frames0) / wall
    sim_rate = (demo.sim.sim_time_played - sim0) / wall
    assert r["failures"] == 0 and r["connections"] >= 60, r
    assert fps >= 0.95 * SCENE_TARGET_HZ, fps
    assert sim_rate >= 0.95, sim_rate
    assert r["mb_per_s_max"] <= 0.5, r


# -- soak -------------------------------------------------------------------------------
def _object_counts() -> collections.Counter:
    gc.collect()
    return collections.Counter(type(o).__name__ for o in gc.get_objects())


def test_soak_2_min_flat_memory_no_thread_or_fd_growth_and_bounded_buffers():
    """A 2-minute soak (the 30-minute one is benchmarks/soak.py): 8 churning clients and a
    stalled one at x8, the app started as `visservo serve` starts it. After a 20 s
    warm-up, RSS grows by at most 5 MB; Python objects, threads and descriptors stay
    flat and every buffer stays at its cap."""
    from app.demo import PLOT_POINTS, TRAIL_POINTS
    from app.sim_thread import HISTORY_ROWS

    with running_demo(freeze_gc=True) as d:
        d.gui.speed.value = "×8"  # fill the 60 s history ring in under 8 s
        proc = _churn(d.port, 8, 118.0, stalled=True)
        time.sleep(20.0)  # warm-up: ring full, clients churning, caches filled
        objs0 = _object_counts()
        threads0, fds0 = _threads_fds()
        peak_threads, rss = threads0, []
        for _ in range(98):
            time.sleep(1.0)
            peak_threads = max(peak_threads, _threads_fds()[0])
            rss.append(_rss_mb())
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err[-2000:]
        time.sleep(1.0)
        objs1 = _object_counts()
        threads1, fds1 = _threads_fds()
        # medians of the first and last 10 s: a single sample can catch a transient
        rss0, rss1 = statistics.median(rss[:10]), statistics.median(rss[-10:])
        print(f"soak: RSS {rss0:.1f} -> {rss1:.1f} MB (max {max(rss):.1f})")
        assert rss1 - rss0 <= 5.0, rss[::10]
        grown = {k: objs1[k] - objs0[k] for k in objs1 if objs1[k] - objs0[k] > 200}
        assert not grown, grown
        assert threads1 <= threads0 and peak_threads <= threads0 + 2, (threads0, peak_threads,
                                                                       threads1)
        assert fds1 <= fds0, (fds0, fds1)
        assert len(d.sim.history()) <= HISTORY_ROWS
        assert len(d._trail_rows()) <= TRAIL_POINTS
        assert all(len(a) <= PLOT_POINTS for a in d.gui.plot_e.data)
        assert len(d.stats.render_ms) <= 2000
        assert d.sim.snapshot.status == "ok" and d.sim.is_alive()


# -- hostile input ----------------------------------------------------------------------
NUMBER_ATTACKS = (math.nan, math.inf, -math.inf, "3", None, True, [1, 2], {"a": 1}, b"\x00")
CHOICE_ATTACKS = ("bogus", "paper", "", 3, None, ["sgn"], "../../etc/passwd")


def test_raw_client_cannot_set_an_invalid_value_for_any_control(demo):
    g = demo.gui
    numbers = (g.d, g.theta0, g.k1, g.k2, g.Vd, g.p0, g.rate, g.eps)
    choices = (g.switch, g.control_rate, g.preset, g.speed)
    cfg0 = demo.cfg

    async def attack():
        async with RawClient(demo.port) as c, RawClient(demo.port) as watcher:
            assert await until(lambda: len(demo.server.get_clients()) == 2)
            for h in numbers:
                for v in NUMBER_ATTACKS:
                    await c.set(_uuid(h), v)
            for h in choices:
                for v in CHOICE_ATTACKS:
                    await c.set(_uuid(h), v)
            # properties a browser never sends: callbacks, options, bounds
            await c.set(_uuid(g.k1), 4.0, update_cb="x", max=1e9)
            await c.send(encode({"type": "GuiUpdateMessage", "uuid": _uuid(g.switch),
                                 "updates": {"options": ["evil"]}}))
            await c.send(encode({"type": "GuiUpdateMessage", "uuid": _uuid(g.k1),
                                 "updates": []}))
            await asyncio.sleep(0.5)
            for h in numbers + choices:  # both browsers show the value in force
                for client in (c, watcher):
                    assert client.values.get(_uuid(h), h.value) == h.value, h.label
        return True

    assert asyncio.run(attack())
    assert demo.cfg == cfg0 and demo.sim.config == cfg0
    assert g.switch.options == ("sgn", "sat", "tanh") and callable(g.k1._impl.update_cb[0])
    assert "rejected" in demo.message
    t = demo.sim.snapshot.t
    assert wait_for(lambda: demo.sim.snapshot.t > t + 0.1, timeout=2.0)  # still running


def test_out_of_range_values_are_clamped_or_rejected_by_the_config_checks(demo):
    g = demo.gui

    async def go():
        async with RawClient(demo.port) as c:
            assert await until(lambda: len(demo.server.get_clients()) == 1)
            await c.set(_uuid(g.k1), 1e300)  # slider: clamped to its max
            assert await until(lambda: demo.sim.config.controller.k1 == g.k1.max)
            eps = demo.cfg.controller.eps
            await c.set(_uuid(g.eps), 1e300)  # number: config says <= 10
            assert await until(lambda: "controller.eps" in demo.message)
            await c.set(_uuid(g.eps), -1.0)
            assert await until(lambda: "must be > 0" in demo.message)
            assert await until(lambda: c.values.get(_uuid(g.eps)) == eps)
            assert g.eps.value == eps and demo.sim.config.controller.eps == eps
            assert await until(lambda: c.values.get(_uuid(g.k1)) == g.k1.max)

    asyncio.run(go())


def test_raw_client_cannot_drive_the_pendant_out_of_range_or_off_its_buttons(demo):
    g = demo.gui
    g.teach.value = True

    async def go():
        async with RawClient(demo.port) as c:
            assert await until(lambda: len(demo.server.get_clients()) == 1)
            for v in CHOICE_ATTACKS:  # not one of the pendant's buttons
                await c.set(_uuid(g.pendant), v)
            await c.set(_uuid(g.teach), "yes")  # a checkbox takes booleans only
            await c.set(_uuid(g.drive_v), 1e300)  # clamped to the slider's max
            assert await until(lambda: demo.sim.snapshot.teach is not None
                               and demo.sim.snapshot.teach.nu == g.drive_v.max)
            await c.set(_uuid(g.drive_omega), math.nan)
            await c.set(_uuid(g.pendant), "■")  # a real button: stop
            assert await until(lambda: demo.sim.snapshot.teach.nu == 0.0)

    asyncio.run(go())
    assert g.teach.value is True and g.drive_omega.value == 0.0
    assert demo.sim.snapshot.status == "ok"


def test_a_client_that_never_said_hello_cannot_change_a_control(demo):
    import websockets
    from raw_client import SUBPROTOCOL

    async def go():
        async with websockets.connect(f"ws://127.0.0.1:{demo.port}",
                                      subprotocols=[SUBPROTOCOL]) as ws:
            await ws.send(gui_update(_uuid(demo.gui.k1), 9.0))  # no camera message first
            await asyncio.sleep(0.3)
        assert demo.gui.k1.value != 9.0 and demo.sim.config.controller.k1 != 9.0

    asyncio.run(go())


def test_malformed_messages_close_only_that_connection(demo):
    import websockets
    from raw_client import SUBPROTOCOL

    junk = (b"\x00\xff garbage", encode({"type": "NoSuchMessage"}), encode({"no": "type"}),
            encode({"type": "GuiUpdateMessage", "uuid": 3}), encode([1, 2, 3]), b"")

    async def go():
        for data in junk:
            try:
                async with websockets.connect(f"ws://127.0.0.1:{demo.port}",
                                              subprotocols=[SUBPROTOCOL]) as ws:
                    await ws.send(data)
                    await asyncio.wait_for(ws.recv(), 1.0)
                    await ws.send("text, not bytes")
                    await asyncio.sleep(0.1)
            except (websockets.WebSocketException, TimeoutError):
                pass
        async with RawClient(demo.port) as c:  # the server still serves
            await c.set(_uuid(demo.gui.k1), 6.0)
            assert await until(lambda: demo.sim.config.controller.k1 == 6.0)

    asyncio.run(go())


# -- concurrency ------------------------------------------------------------------------
def test_two_clients_moving_one_control_agree_on_the_value_in_force(demo):
    g = demo.gui
    uid = _uuid(g.k1)

    async def go():
        async with RawClient(demo.port) as a, RawClient(demo.port) as b, \
                RawClient(demo.port) as watcher:
            assert await until(lambda: len(demo.server.get_clients()) == 3)
            for rnd in range(5):
                va = [1.0 + 0.1 * i + rnd for i in range(20)]
                vb = [15.0 - 0.1 * i - rnd for i in range(20)]
                for x, y in zip(va, vb, strict=True):
                    await asyncio.gather(a.set(uid, x), b.set(uid, y))
                    if rnd % 2:  # mixed with values the checks refuse
                        await b.set(uid, math.nan)
                await asyncio.sleep(0.4)

                def agreed():
                    v = demo.sim.config.controller.k1
                    return g.k1.value == v == demo.cfg.controller.k1 and all(
                        c.values.get(uid) == v for c in (a, b, watcher))
                assert await until(agreed, timeout=3.0), (
                    rnd, demo.sim.config.controller.k1, g.k1.value, a.values.get(uid),
                    b.values.get(uid), watcher.values.get(uid))

    asyncio.run(go())


# -- faults -----------------------------------------------------------------------------
def test_exception_in_a_gui_callback_is_reported_and_the_server_survives(demo):
    def boom(_cfg):
        raise RuntimeError("injected")

    demo.sim.submit_config = boom

    async def go():
        async with RawClient(demo.port) as c:
            assert await until(lambda: len(demo.server.get_clients()) == 1)
            await c.set(_uuid(demo.gui.k2), 4.0)  # the browser's path
            assert await until(lambda: "internal error" in demo.gui.status.content)
            await c.set(_uuid(demo.gui.reset), True)
            t = demo.sim.snapshot.t
            assert await until(lambda: demo.sim.snapshot.t < t)  # reset still works

    asyncio.run(go())
    assert demo.server.get_port() == demo.port and demo.sim.is_alive()


def test_exception_inside_the_sim_loop_pauses_with_a_message_and_reset_recovers(demo):
    def broken(self, duration):
        raise FloatingPointError("injected")

    demo.sim._stepper.advance = broken.__get__(demo.sim._stepper)
    assert wait_for(lambda: demo.sim.snapshot.status == "error", timeout=2.0)
    assert demo.sim.is_alive() and not demo.sim.snapshot.playing
    assert wait_for(lambda: "internal error in the simulation" in demo.gui.status.content,
                    timeout=2.0)
    demo._on_button("reset")
    assert wait_for(lambda: demo.sim.snapshot.status == "ok" and demo.sim.snapshot.playing
                    and demo.sim.snapshot.t > 0.1, timeout=3.0)


def test_non_finite_state_never_reaches_history_or_scene(demo):
    from visservo.simulate import Stepper

    def poisoned(self, duration):
        rows, status = Stepper.advance(self, duration)
        rows[len(rows) // 2:] = np.nan
        self.y = self.y * np.nan
        return rows, status

    demo.sim._stepper.advance = poisoned.__get__(demo.sim._stepper)
    assert wait_for(lambda: demo.sim.snapshot.status == "diverged", timeout=2.0)
    assert np.isfinite(demo.sim.history()).all() and np.isfinite(demo.sim.snapshot.row).all()
    assert wait_for(lambda: "diverged" in demo.gui.status.content, timeout=2.0)
    demo._on_button("reset")
    assert wait_for(lambda: demo.sim.snapshot.status == "ok" and demo.sim.snapshot.t > 0.1,
                    timeout=3.0)


@pytest.mark.parametrize("overrides", [
    {"controller": {"k1": 1e4, "k2": 1e4}},
    {"controller": {"Vd": 0.0, "switch": "sgn"}},
    {"camera": {"d": 1e-6}},
], ids=["huge-gains", "Vd0-sgn", "scale-near-0"])
def test_hard_configs_run_or_pause_with_a_message_and_reset_recovers(overrides):
    from app.demo import Demo

    d = Demo(config.load("figure8").replace(**overrides), port=free_port())
    d.start()
    try:
        time.sleep(1.5)
        snap = d.sim.snapshot
        assert np.isfinite(snap.row).all() and np.isfinite(d.sim.history()).all()
        assert snap.status in ("ok", "diverged") and d.sim.is_alive()
        if snap.status == "diverged":
            assert wait_for(lambda: "diverged" in d.gui.status.content, timeout=2.0)
            d.gui.k1.value, d.gui.k2.value = 3.0, 2.0  # as a user would, then reset
            d._on_button("reset")
            assert wait_for(lambda: d.sim.snapshot.status == "ok" and d.sim.snapshot.t > 0.3,
                            timeout=3.0)
        assert d._publisher.is_alive() and d.stats.scene_frames > 0
    finally:
        d.stop()


# -- shutdown ---------------------------------------------------------------------------
def _hold_clients(port: int, n: int, ready: threading.Event, done: threading.Event) -> None:
    async def go():
        clients = [RawClient(port) for _ in range(n)]
        for c in clients:
            await c.__aenter__()
        ready.set()
        while not done.is_set():
            await asyncio.sleep(0.05)
        # the server is gone: closing may fail or time out, that is the point
        await asyncio.gather(*(asyncio.wait_for(c.__aexit__(), 1.0) for c in clients),
                             return_exceptions=True)

    asyncio.run(go())


def test_stop_with_30_clients_connected_is_fast_and_leaves_nothing():
    from app.demo import Demo

    before = set(threading.enumerate())
    port = free_port()
    d = Demo(config.load("figure8"), port=port)
    d.start()
    ready, done = threading.Event(), threading.Event()
    holder = threading.Thread(target=_hold_clients, args=(port, 30, ready, done))
    holder.start()
    try:
        assert ready.wait(20) and wait_for(lambda: len(d.server.get_clients()) == 30, 10)
        for v in (4.0, 5.0, 6.0):  # make viser's callback pool start threads
            d.server.gui._thread_executor.submit(lambda v=v: d.gui.k1.__setattr__("value", v))
        t0 = time.perf_counter()
        d.stop()
        assert time.perf_counter() - t0 < 2.0
        assert wait_for(lambda: _port_is_free(port), timeout=2.0)
    finally:
        done.set()
        holder.join(10)
    assert wait_for(lambda: not (set(threading.enumerate()) - before), timeout=3.0), \
        [t.name for t in set(threading.enumerate()) - before]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_with_30_clients_connected_exits_within_2_s(sig):
    port = free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "visservo.cli", "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    ready, done = threading.Event(), threading.Event()
    holder = threading.Thread(target=_hold_clients, args=(port, 30, ready, done))
    try:
        for line in proc.stdout:
            if "serving on" in line:
                break
        holder.start()
        assert ready.wait(20)
        time.sleep(0.5)
        t0 = time.perf_counter()
        proc.send_signal(sig)
        assert proc.wait(timeout=5) == 0
        assert time.perf_counter() - t0 < 2.0
        assert wait_for(lambda: _port_is_free(port), timeout=1.0)
    finally:
        done.set()
        proc.kill()
        if holder.is_alive() or holder.ident is not None:
            holder.join(10)


# -- exposure ---------------------------------------------------------------------------
def test_loopback_by_default_and_a_warning_for_other_hosts(capsys):
    from app.server import serve_main
    from visservo.cli import build_parser

    for host, warned in (("127.0.0.1", False), ("0.0.0.0", True)):
        argv = ["serve", "--port", str(free_port()), "--headless", "--duration", "0.3"]
        args = build_parser().parse_args(argv + (["--host", host] if warned else []))
        assert args.host == host and serve_main(args) == 0
        err = capsys.readouterr().err
        assert ("warning: --host 0.0.0.0 exposes the demo" in err) == warned, err
