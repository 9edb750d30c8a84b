"""Benchmark the live app with one real headless Chromium connected.

Usage: .venv/bin/python benchmarks/bench_app.py [--seconds 20]

The server runs in a child process (so its CPU time is its own); bytes are counted by
wrapping websockets' ServerConnection.send, the call viser's message producer makes for
every outgoing window (viser/infra/_infra.py, _message_producer).
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync"]
SETTLE_S = 8.0  # the page's main thread freezes a few seconds compiling shaders


def _count_bytes() -> dict[int, int]:
    from websockets.asyncio.server import ServerConnection

    sent: dict[int, int] = {}
    original = ServerConnection.send

    async def send(self, message, *args, **kwargs):
        sent[id(self)] = sent.get(id(self), 0) + len(message)
        return await original(self, message, *args, **kwargs)

    ServerConnection.send = send
    return sent


def run_server(port: int, seconds: float) -> None:
    """Child: serve, wait for a browser, measure for `seconds`, print one JSON line."""
    import warnings

    warnings.filterwarnings("ignore", message="First-class function type")
    sys.path.insert(0, str(ROOT))
    sent = _count_bytes()
    import numpy as np

    from app.demo import Demo
    from visservo import config
    from visservo.render import CameraView, render_camera_view

    demo = Demo(config.load("figure8"), port=port)
    connected = threading.Event()
    demo.server.on_client_connect(lambda _c: connected.set())
    demo.start(freeze_gc=True)  # as visservo serve does
    print("READY", demo.port, flush=True)
    if not connected.wait(60):
        print(json.dumps({"error": "no browser connected"}), flush=True)
        demo.stop()
        return
    time.sleep(SETTLE_S)
    sent.clear()
    demo.stats = type(demo.stats)()
    sim0, cpu0, wall0 = demo.sim.sim_time_played, time.process_time(), time.perf_counter()
    time.sleep(seconds)
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    s = demo.stats.summary(demo.sim.sim_time_played - sim0, demo.sim.speed)
    clients = max(1, len(sent))
    cam = demo.sim.config.camera
    path = demo._drawn["path_m"]  # the real path, and trails along it, as in the app
    view = CameraView((0.3, 0.2, 0.5), (0.35, 0.25, 0.4), path[:200] + 0.01, path[:200],
                      path, 1.0, 0.01)
    render_camera_view(cam, view)
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        render_camera_view(cam, view)
        times.append(1e3 * (time.perf_counter() - t0))
    demo.stop()
    out = dict(s, cpu_percent=100 * cpu / wall, clients=len(sent),
               bytes_per_client_per_s=sum(sent.values()) / clients / wall,
               render_ms_isolated=float(np.median(times)))
    print("RESULT " + json.dumps(out), flush=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_browser(url: str, child: subprocess.Popen) -> str:
    """Parent: keep one Chromium on the page until the child prints its result."""
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="visservo-bench-")
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, args=LAUNCH_ARGS, headless=True,
                viewport={"width": 1400, "height": 900})
            page = ctx.new_page()
            page.goto(url)
            for line in child.stdout:
                if line.startswith("RESULT") or '"error"' in line:
                    ctx.close()
                    return line
            ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return ""


def report(r: dict) -> None:
    rows = [("scene updates/s", r["scene_fps"], ">= 30", r["scene_fps"] >= 30),
            ("camera images/s", r["images_per_s"], ">= 15", r["images_per_s"] >= 15),
            ("server CPU % of one core", r["cpu_percent"], "<= 30", r["cpu_percent"] <= 30),
            ("bytes/s per client (MB/s)", r["bytes_per_client_per_s"] / 1e6, "<= 0.5",
             r["bytes_per_client_per_s"] <= 0.5e6),
            ("camera render, median ms (isolated)", r["render_ms_isolated"], "<= 2",
             r["render_ms_isolated"] <= 2),
            ("camera render, median ms (in app)", r["render_ms_median"], "<= 2",
             r["render_ms_median"] <= 2)]
    print(f"measured over {r['wall_s']:.1f} s with {r['clients']} browser(s); sim time "
          f"{r['sim_s']:.2f} s ({r['sim_over_wall']:.2f} x wall)")
    for name, value, target, ok in rows:
        print(f"  {name:38s} {value:8.3f}   target {target:7s} {'ok' if ok else 'MISSED'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--server", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.server is not None:
        run_server(args.server, args.seconds)
        return 0
    if not Path(CHROMIUM).exists():
        print(f"bench_app: {CHROMIUM} is missing", file=sys.stderr)
        return 2
    child = subprocess.Popen([sys.executable, __file__, "--server", str(_free_port()),
                              "--seconds", str(args.seconds)], stdout=subprocess.PIPE,
                             text=True, cwd=ROOT)
    try:
        for line in child.stdout:
            if line.startswith("READY"):
                port = int(line.split()[1])
                break
        else:
            print("bench_app: the server did not start", file=sys.stderr)
            return 1
        line = run_browser(f"http://127.0.0.1:{port}/", child)
        if not line.startswith("RESULT"):
            print(f"bench_app: no result: {line.strip()}", file=sys.stderr)
            return 1
        report(json.loads(line[len("RESULT "):]))
        return 0
    finally:
        child.wait(timeout=10)
        child.kill()


if __name__ == "__main__":
    sys.exit(main())
