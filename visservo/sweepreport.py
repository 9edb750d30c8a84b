"""Files of a sweep: sweep.csv and a heatmap of the settle time (grey: never)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_sweep(xs: np.ndarray, ys: np.ndarray, settle: np.ndarray, names: tuple[str, str],
                duration: float, threshold: float, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "sweep.csv", "w") as f:
        f.write(f"{names[0]},{names[1]},settle_time\n")
        for j, yv in enumerate(ys):
            for i, xv in enumerate(xs):
                s = settle[j, i]
                f.write(f"{xv:.10g},{yv:.10g},{'never' if not np.isfinite(s) else f'{s:.6g}'}\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6.5))
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
    masked = np.ma.masked_invalid(np.where(np.isfinite(settle), settle, np.nan))
    dx, dy = (xs[1] - xs[0]) / 2, (ys[1] - ys[0]) / 2
    im = ax.imshow(masked, origin="lower", aspect="auto", cmap=cmap, vmin=0, vmax=duration,
                   extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy))
    fig.colorbar(im, ax=ax, label=f"time after which |e| stays below {threshold:g} (s)")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    never = int(np.sum(~np.isfinite(settle)))
    ax.set_title(f"Settle time over {settle.size} runs of {duration:g} s "
                 f"(grey: never, {never} runs)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_dir / "sweep.png", dpi=110)
    plt.close(fig)
