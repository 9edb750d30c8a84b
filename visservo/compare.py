"""Baselines side by side: the same reference, camera and start, one run per control law."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from visservo.config import Config, ConfigError, ControllerConfig
from visservo.report import settle_time, summary
from visservo.simulate import SimResult, simulate

LAWS = ("paper", "kanayama", "adaptive")
COLORS = {"paper": "tab:blue", "kanayama": "tab:red", "adaptive": "tab:green"}


def parse_laws(text: str) -> tuple[str, ...]:
    laws = tuple(w.strip() for w in text.split(",") if w.strip())
    bad = [w for w in laws if w not in LAWS]
    if bad or not laws:
        raise ConfigError(f"--controllers {text!r}: a comma-separated list of {', '.join(LAWS)}")
    return laws


def run_compare(cfg: Config, laws: tuple[str, ...] = LAWS) -> dict[str, SimResult]:
    """One run per law; each keeps cfg's other controller keys (gains, limits)."""
    out = {}
    for law in laws:
        c = cfg.replace(controller={"kind": law})
        out[law] = simulate(c)
    return out


def world_distance(res: SimResult) -> np.ndarray:
    return np.hypot(res["X"] - res["Xd"], res["Y"] - res["Yd"])


def write_compare(results: dict[str, SimResult], out_dir: Path) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    first = next(iter(results.values()))
    cols, names = [first.t], ["t"]
    for law, res in results.items():
        cols.append(res.e_norm)
        names.append(f"e_norm_{law}")
        if res.has_world:
            cols.append(world_distance(res))
            names.append(f"distance_{law}")
    n = min(len(c) for c in cols)
    np.savetxt(out_dir / "compare.csv", np.column_stack([c[:n] for c in cols]), delimiter=",",
               header=",".join(names), comments="", fmt="%.10g")
    s = {law: {k: v for k, v in summary(r).items() if k != "config"} for law, r in results.items()}
    s["config"] = first.config.replace(controller={"kind": "paper"}).to_dict()
    (out_dir / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
    _figures(results, out_dir)
    return s


def _figures(results: dict[str, SimResult], out_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(results.values()))
    cfg = first.config
    ctl: ControllerConfig = cfg.controller
    title = (f"d={cfg.camera.d:.3g}, theta0={cfg.camera.theta0:g}; kanayama assumes "
             f"d_hat = {ctl.d_hat_scale:g} d, theta0 error {ctl.theta0_hat_error:g} rad")
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for law, res in results.items():
        axes[0].semilogy(res.t, res.e_norm, color=COLORS[law], lw=1.2, label=law)
        if res.has_world:
            axes[1].semilogy(res.t, world_distance(res), color=COLORS[law], lw=1.2, label=law)
    axes[0].set_ylabel("|e| (image units)")
    axes[1].set_ylabel("world distance (m)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Control laws compared on the same run\n" + title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out_dir / "compare_errors.png", dpi=110)
    plt.close(fig)

    if first.has_world:
        fig, ax = plt.subplots(figsize=(8, 6))
        ax.plot(first["Xd"], first["Yd"], color="tab:orange", lw=2.5, alpha=0.7, label="reference")
        for law, res in results.items():
            ax.plot(res["X"], res["Y"], color=COLORS[law], lw=1.0, label=law)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_xlabel("X (m)")
        ax.set_ylabel("Y (m)")
        ax.set_title("World paths\n" + title, fontsize=10)
        fig.tight_layout()
        fig.savefig(out_dir / "compare_world.png", dpi=110)
        plt.close(fig)

    if "adaptive" in results:
        res = results["adaptive"]
        fig, ax = plt.subplots(figsize=(9, 3.5))
        ax.plot(res.t, res["p"], color=COLORS["adaptive"], label=r"$\hat\theta$ (estimate of 1/d)")
        ax.axhline(1 / cfg.camera.d, color="k", ls="--", lw=1, label=f"1/d = {1 / cfg.camera.d:.3g}")
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title("Adaptive law: its depth estimate against the truth", fontsize=10)
        fig.tight_layout()
        fig.savefig(out_dir / "adaptive_estimate.png", dpi=110)
        plt.close(fig)


def headline(results: dict[str, SimResult]) -> list[str]:
    lines = []
    for law, res in results.items():
        st = settle_time(res.t, res.e_norm)
        line = f"{law:9s} final |e| {res.e_norm[-1]:.3g}, settles {'never' if st is None else f'{st:.1f} s'}"
        if res.has_world:
            line += f", world distance {100 * world_distance(res)[-1]:.2f} cm"
        lines.append(line)
    return lines
