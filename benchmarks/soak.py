"""Soak: the app for N minutes under churning raw clients plus a stalled one (issue 7).

Usage: .venv/bin/python benchmarks/soak.py [--minutes 30] [--clients 10] [--speed ×1]

Prints RSS, threads (/proc/self/task) and open fds at start, after warm-up and at the
end, and the sizes of the bounded buffers. Warm-up: min(2 min, a fifth of the run), at
least 15 s; the RSS growth after it should be <= 5 MB.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def probe() -> dict:
    rss = next(int(x.split()[1]) / 1024 for x in Path("/proc/self/status").read_text()
               .splitlines() if x.startswith("VmRSS:"))
    return {"rss_mb": rss, "threads": len(os.listdir("/proc/self/task")),
            "fds": len(os.listdir("/proc/self/fd"))}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--clients", type=int, default=10)
    ap.add_argument("--speed", default="×1", help="simulation speed entry, e.g. ×8")
    a = ap.parse_args()
    warnings.filterwarnings("ignore", message="First-class function type")
    from app.demo import PLOT_POINTS, SCENE_HZ, TRAIL_POINTS, Demo
    from app.sim_thread import HISTORY_ROWS
    from visservo import config

    seconds = 60 * a.minutes
    warm = max(15.0, min(120.0, seconds / 5))
    start = probe()
    demo = Demo(config.load("figure8"), port=0)
    demo.start(freeze_gc=True)  # as visservo serve does
    demo.gui.speed.value = a.speed
    cmd = [sys.executable, str(ROOT / "tests" / "raw_client.py"), str(demo.port),
           "--clients", str(a.clients), "--seconds", str(seconds), "--stalled"]
    clients = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    try:
        time.sleep(warm)
        warmed = probe()
        frames0, sim0, tw = demo.stats.scene_frames, demo.sim.sim_time_played, time.perf_counter()
        peak = dict(warmed)
        while time.perf_counter() - t0 < seconds:
            time.sleep(5.0)
            peak = {k: max(v, probe()[k]) for k, v in peak.items()}
        wall = time.perf_counter() - tw
        fps = (demo.stats.scene_frames - frames0) / wall
        sim_rate = (demo.sim.sim_time_played - sim0) / wall
        r = json.loads(clients.communicate(timeout=60)[0])
        end = probe()
        buffers = {"history rows": (len(demo.sim.history()), HISTORY_ROWS),
                   "trail points": (len(demo._trail_rows()), TRAIL_POINTS),
                   "plot points": (max(len(x) for x in demo.gui.plot_e.data), PLOT_POINTS),
                   "render timings kept": (len(demo.stats.render_ms), 2000)}
        status = demo.sim.snapshot.status
    finally:
        demo.stop()
        clients.kill()
    print(f"soak {a.minutes:g} min, speed {a.speed}, {a.clients} churning clients + 1 stalled "
          f"({r['connections']} connections, {r['failures']} failures), warm-up {warm:.0f} s")
    for name, p in (("start", start), ("after warm-up", warmed), ("peak after warm-up", peak),
                    ("end", end)):
        print(f"  {name:>18}: RSS {p['rss_mb']:.1f} MB, threads {p['threads']}, fds {p['fds']}")
    growth = end["rss_mb"] - warmed["rss_mb"]
    print(f"  RSS growth after warm-up: {growth:+.1f} MB; scene {fps:.1f} frames/s "
          f"(target {SCENE_HZ - 1:g}); sim {sim_rate:.3f} x wall x speed; run status {status}")
    print("  buffers: " + ", ".join(f"{k} {n} (cap {c})" for k, (n, c) in buffers.items()))
    ok = (growth <= 5.0 and end["threads"] <= warmed["threads"] and end["fds"] <= warmed["fds"]
          and all(n <= c for n, c in buffers.values()) and status == "ok")
    print("PASS" if ok else "FAIL", "(RSS growth <= 5 MB, no thread/fd growth, bounded buffers)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
