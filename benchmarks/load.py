"""Load: 30 raw viser clients connecting and disconnecting every 2-6 s (issue 7).

Usage: .venv/bin/python benchmarks/load.py [--seconds 60] [--clients 30]

The app runs here; the clients (tests/raw_client.py) run in a child process so they do
not share the server's GIL. Half the time with the churning clients only, half with a
stalled client added (connected, never reading). Prints one line per figure.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENE_TARGET_HZ = 30.0


def phase(demo, clients: int, seconds: float, stalled: bool) -> dict:
    frames0, sim0, t0 = demo.stats.scene_frames, demo.sim.sim_time_played, time.perf_counter()
    cmd = [sys.executable, str(ROOT / "tests" / "raw_client.py"), str(demo.port),
           "--clients", str(clients), "--seconds", str(seconds)] + (["--stalled"] * stalled)
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    r = json.loads(out)
    r["scene_fps"] = (demo.stats.scene_frames - frames0) / wall
    r["sim_over_wall"] = (demo.sim.sim_time_played - sim0) / wall
    return r


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--clients", type=int, default=30)
    a = ap.parse_args()
    warnings.filterwarnings("ignore", message="First-class function type")
    from app.demo import Demo
    from visservo import config

    demo = Demo(config.load("figure8"), port=0)
    demo.start(freeze_gc=True)  # as visservo serve does
    try:
        time.sleep(2.0)
        churn = phase(demo, a.clients, a.seconds / 2, stalled=False)
        stall = phase(demo, a.clients, a.seconds / 2, stalled=True)
    finally:
        demo.stop()
    for name, r in (("churning", churn), ("churning + stalled", stall)):
        print(f"{name}: {r['clients']} clients, {r['connections']} connections, "
              f"{r['failures']} failures in {r['seconds']:.0f} s; scene {r['scene_fps']:.1f} "
              f"frames/s = {100 * r['scene_fps'] / SCENE_TARGET_HZ:.1f} % of "
              f"{SCENE_TARGET_HZ:g}; sim {r['sim_over_wall']:.3f} x wall; per client "
              f"{r['mb_per_s_mean']:.3f} MB/s mean, {r['mb_per_s_max']:.3f} max")
    print(f"stalled-client effect: scene {stall['scene_fps'] - churn['scene_fps']:+.2f} "
          f"frames/s, per-client {stall['mb_per_s_mean'] - churn['mb_per_s_mean']:+.3f} MB/s")
    ok = all(r["scene_fps"] >= 0.95 * SCENE_TARGET_HZ and r["mb_per_s_max"] <= 0.5
             and r["failures"] == 0 for r in (churn, stall))
    print("PASS" if ok else "FAIL", "(>= 95 % of the publish rate, <= 0.5 MB/s per client)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
