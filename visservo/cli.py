"""visservo: visual-servo tracking of a unicycle under a fixed, uncalibrated ceiling camera.

Subcommands: run (a headless simulation writing data and figures), presets, serve (the
live web demonstrator).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from visservo import config
from visservo.config import ConfigError

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2 (argparse prints usage first)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _add_config_args(p: argparse.ArgumentParser, default_preset: str | None) -> None:
    p.add_argument("--preset", default=default_preset,
                   help=f"a shipped preset ({', '.join(config.preset_names())}); "
                        f"default {default_preset}")
    p.add_argument("--config", metavar="FILE.toml",
                   help="a TOML file with [camera] [controller] [reference] [robot] [sim] "
                        "tables; its values override the preset's")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE",
                   help="override one value, e.g. --set camera.d=0.25 (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="visservo", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a simulation headless and write run.csv, "
                                     "summary.json and figures",
                         formatter_class=argparse.RawDescriptionHelpFormatter,
                         epilog="configuration keys:\n" + config.describe_keys())
    _add_config_args(run, "paper")
    run.add_argument("--duration", type=str, metavar="S",
                     help="simulated time in seconds (overrides sim.duration)")
    run.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    run.add_argument("--no-figures", action="store_true", help="write only run.csv and summary.json")
    run.add_argument("--video", action="store_true",
                     help="also write camera.mp4, the camera view of the run (physical mode)")
    run.add_argument("--reference", metavar="FILE.csv",
                     help="repeat a recording made with visservo teach (sets reference.kind = "
                          "recorded and reference.file)")

    teach = sub.add_parser("teach", help="drive the robot open loop and record what the "
                                         "camera sees, as a reference to repeat")
    _add_config_args(teach, "figure8")
    teach.add_argument("--drive", required=True, metavar="V,OMEGA,S;...",
                       help="segments of constant speed (m/s) and turn rate (rad/s), e.g. "
                            "'0.3,0.4,8;0.3,-0.4,8'")
    teach.add_argument("--out", required=True, metavar="FILE.csv", help="the recording to write")

    cmp_ = sub.add_parser("compare", help="run several control laws on the same reference and "
                                          "write compare.csv, summary.json and figures")
    _add_config_args(cmp_, "figure8")
    cmp_.add_argument("--controllers", default="paper,kanayama,adaptive",
                      help="comma-separated laws: paper, kanayama, adaptive (default: all)")
    cmp_.add_argument("--duration", type=str, metavar="S", help="simulated time, s")
    cmp_.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")

    sw = sub.add_parser("sweep", help="a gain map: settle time over a grid of two parameters "
                                      "(the paper's error system, many runs at once)")
    _add_config_args(sw, "paper")
    sw.add_argument("--x", required=True, metavar="SECTION.KEY=LO:HI:N",
                    help="horizontal axis, e.g. controller.k1=1:100:64")
    sw.add_argument("--y", required=True, metavar="SECTION.KEY=LO:HI:N",
                    help="vertical axis, e.g. controller.k2=0.5:20:64")
    sw.add_argument("--duration", type=str, metavar="S", help="simulated time per run, s")
    sw.add_argument("--threshold", type=float, default=1e-2, help="|e| threshold (default 0.01)")
    sw.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")

    sub.add_parser("presets", help="list the shipped presets")

    serve = sub.add_parser("serve", help="start the live web demonstrator (viser)")
    _add_config_args(serve, "figure8")
    serve.add_argument("--host", default="127.0.0.1",
                       help="interface to bind (default 127.0.0.1, this machine only)")
    serve.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    serve.add_argument("--out", metavar="DIR",
                       help="folder for recordings made in the browser (default: a new "
                            "temporary folder, printed at start)")
    serve.add_argument("--headless", action="store_true",
                       help="run the app's loop without a browser and print frame statistics")
    serve.add_argument("--duration", type=str, metavar="S",
                       help="with --headless: wall-clock seconds to run (default 5)")
    return parser


def _overrides(args: argparse.Namespace) -> list[str]:
    extra = list(args.overrides)
    if getattr(args, "duration", None) is not None and args.command in ("run", "compare", "sweep"):
        extra.append(f"sim.duration={args.duration}")
    if getattr(args, "reference", None):
        extra += ["reference.kind=recorded", f"reference.file={_toml_string(args.reference)}"]
    return extra


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def cmd_teach(args: argparse.Namespace) -> int:
    from visservo.recording import parse_drive, save_recording, teach

    segments = parse_drive(args.drive)
    cfg = config.load(args.preset, args.config, _overrides(args))
    rec, dropped = teach(cfg, segments)
    note = f"camera d={cfg.camera.d:g} theta0={cfg.camera.theta0:g} (for reference only)"
    save_recording(args.out, rec, note + (f"; {dropped}" if dropped else ""))
    print(f"recorded {rec.t.size} frames over {rec.duration:.2f} s to {args.out}"
          + (f" ({dropped})" if dropped else ""))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from visservo.report import write_all
    from visservo.simulate import simulate

    cfg = config.load(args.preset, args.config, _overrides(args))
    res = simulate(cfg)
    s = write_all(res, Path(args.out), figures=not args.no_figures, video=args.video)
    settle = s["settle_time"]
    line = (f"{args.preset or 'config'}: {s['duration']:g} s simulated, final |e| = "
            f"{s['final_e_norm']:.3g}, |e| < {s['settle_threshold']:g} after "
            f"{'never' if settle is None else f'{settle:.2f} s'}")
    if "final_world_distance" in s:
        line += (f", world distance {100 * s['final_world_distance']:.2f} cm, heading "
                 f"{abs(s['final_heading_error']) * 57.29578:.2f} deg")
    print(line)
    print(f"wrote {args.out}/run.csv, summary.json, config.toml"
          + ("" if args.no_figures else ", figures") + (", camera.mp4" if args.video else ""))
    if not s["assumption1_holds"]:
        print(f"visservo: note: Vd = {res.config.controller.Vd:g} is below the reference's "
              f"largest speed {s['reference_max_nud']:.3g} m/s (Assumption 1 fails)",
              file=sys.stderr)
    if res.status != "ok":
        print(f"visservo: warning: {res.message}", file=sys.stderr)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from visservo import compare

    laws = compare.parse_laws(args.controllers)
    cfg = config.load(args.preset, args.config, _overrides(args))
    results = compare.run_compare(cfg, laws)
    compare.write_compare(results, Path(args.out))
    print("\n".join(compare.headline(results)))
    print(f"wrote {args.out}/compare.csv, summary.json and figures")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    import math

    from visservo import batch
    from visservo.sweepreport import write_sweep

    cfg = config.load(args.preset, args.config, _overrides(args))
    if not (math.isfinite(args.threshold) and args.threshold > 0):
        raise ConfigError(f"--threshold {args.threshold}: must be a positive number")

    def progress(done: int, total: int) -> None:
        bar = "#" * (30 * done // total)
        print(f"\rsweep [{bar:30s}] {done}/{total} rows", end="", file=sys.stderr, flush=True)

    xs, ys, settle, names = batch.sweep(cfg, args.x, args.y, cfg.sim.duration, args.threshold,
                                        progress)
    print(file=sys.stderr)
    write_sweep(xs, ys, settle, names, cfg.sim.duration, args.threshold, Path(args.out))
    never = int((~np.isfinite(settle)).sum())
    print(f"{settle.size} runs of {cfg.sim.duration:g} s: {never} never settle; "
          f"wrote {args.out}/sweep.csv and sweep.png")
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    for name in config.preset_names():
        print(f"{name:10s} {config.preset_description(name)}")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from app.server import serve_main

    return serve_main(args)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handler = {"run": cmd_run, "compare": cmd_compare, "sweep": cmd_sweep, "teach": cmd_teach,
               "presets": cmd_presets, "serve": cmd_serve}[args.command]
    try:
        return handler(args)
    except ConfigError as exc:
        print(f"visservo: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"visservo: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
