"""`visservo serve`: start the demonstrator, print its URL, stop on Ctrl-C or SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from app.demo import Demo
from visservo import config
from visservo.config import ConfigError

DEFAULT_HEADLESS_S = 5.0
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def _duration(text: str | None) -> float:
    if text is None:
        return DEFAULT_HEADLESS_S
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"--duration {text!r}: must be a number of seconds") from None
    if not (value > 0 and value < 1e6):
        raise ConfigError(f"--duration {text}: must be > 0 and < 1e6 seconds")
    return value


def format_stats(s: dict[str, float]) -> str:
    return (f"wall {s['wall_s']:.1f} s: scene {s['scene_fps']:.1f} frames/s, camera images "
            f"{s['images_per_s']:.1f}/s, frustum textures {s['frustum_images_per_s']:.1f}/s, "
            f"plots {s['plots_per_s']:.1f}/s; sim time {s['sim_s']:.2f} s "
            f"(= {s['sim_over_wall']:.2f} x wall at speed x{s['speed']:g}); render "
            f"{s['render_ms_median']:.2f} ms median, {s['render_ms_p95']:.2f} ms p95")


def serve_main(args: argparse.Namespace) -> int:
    """Run the app until a signal (or --duration with --headless); returns an exit code."""
    duration = _duration(args.duration) if args.headless else None
    if args.duration is not None and not args.headless:
        raise ConfigError("--duration only applies with --headless")
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port}: must be 0..65535")
    if args.host not in LOOPBACK:
        print(f"visservo: warning: --host {args.host} exposes the demo: anyone who can reach "
              "this machine on the network can watch the run and change every control",
              file=sys.stderr)
    preset = args.preset or "figure8"
    cfg = config.load(preset, args.config, args.overrides)
    out = getattr(args, "out", None)
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    try:
        demo = Demo(cfg, preset=preset, host=args.host, port=args.port, out_dir=out)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the folder ({exc.strerror})") from None
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        demo.start(freeze_gc=True)
        host = f"[{args.host}]" if ":" in args.host else args.host  # an IPv6 address
        print(f"visservo: serving on http://{host}:{demo.port}"
              + (f" (headless for {duration:g} s)" if duration else " - Ctrl-C to stop"),
              flush=True)
        print(f"visservo: recordings made in the browser are saved in {demo.out_dir}",
              flush=True)
        # Poll: a signal may land on another thread, and then the main thread only runs
        # the Python handler once it wakes up by itself.
        deadline = None if duration is None else time.monotonic() + duration
        while not stop.wait(0.05):
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        t0 = time.perf_counter()
        demo.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if args.headless:
        print(format_stats(demo.stats.summary(demo.sim.sim_time_played, demo.sim.speed)))
    print(f"visservo: stopped in {1e3 * (time.perf_counter() - t0):.0f} ms", flush=True)
    return 0
