"""A gain map computed in the background while the live run goes on.

The map runs the paper's error system of the current setup (its reference, camera d, gains
and the error at the robot's start) on a grid of two parameters, on one core so the live
simulation keeps the other, and renders the settle-time heatmap as an image.
"""

from __future__ import annotations

import threading

import cv2
import numpy as np
from numba import set_num_threads

from visservo import batch, simulate
from visservo.config import Config, ConfigError

AXES = {  # label -> (section.key, lo, hi)
    "k1": ("controller.k1", 0.5, 20.0),
    "k2": ("controller.k2", 0.2, 10.0),
    "Vd": ("controller.Vd", 0.3, 2.0),
    "p(0)": ("controller.p0", -5.0, 5.0),
    "d": ("camera.d", 0.15, 1.0),
}
GRID = 24
DURATION = 40.0
SIZE = 320


def error_system_of(cfg: Config) -> Config:
    """The error-mode twin of a physical config: same e(0), xd(0), gains, camera d."""
    if cfg.sim.mode == "error":
        return cfg
    stepper = simulate.Stepper(cfg)
    y = simulate.physical_to_error_state(cfg, stepper.y)
    return cfg.replace(sim={"mode": "error", "control_rate": 0.0},
                       vision={"measurement": "truth"},
                       controller={"kind": "paper", "theta0_hat_error": 0.0},
                       camera={"alpha_ratio": 1.0, "d_amplitude": 0.0},
                       robot={"e1": float(y[0]), "e2": float(y[1]), "e3": float(y[2])})


def heatmap_image(xs, ys, settle, names, duration: float) -> np.ndarray:
    """RGB image of the map: viridis by settle time, grey for never, axes labelled."""
    norm = np.clip(np.nan_to_num(settle, posinf=duration) / duration, 0, 1)
    cells = cv2.applyColorMap((255 * norm).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[:, :, ::-1]
    cells[~np.isfinite(settle)] = (190, 190, 190)
    cells = cv2.resize(np.flipud(cells).copy(), (SIZE, SIZE), interpolation=cv2.INTER_NEAREST)
    img = np.full((SIZE + 60, SIZE + 70, 3), 255, np.uint8)
    img[10:10 + SIZE, 60:60 + SIZE] = cells
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, f"{names[0]}: {xs[0]:g} .. {xs[-1]:g}", (60, SIZE + 32), font, 0.45,
                (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"grey: never below 1e-2 in {duration:g} s; yellow: slow", (60, SIZE + 52),
                font, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, f"{ys[-1]:g}", (4, 22), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"{ys[0]:g}", (4, SIZE + 8), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, names[1], (4, SIZE // 2), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


class GainMap:
    """At most one map at a time; progress and the result are read by the publisher."""

    def __init__(self) -> None:
        self.progress = ""
        self.image: np.ndarray | None = None
        self.seq = 0
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, cfg: Config, x_label: str, y_label: str) -> str:
        if self.busy:
            return "a gain map is already being computed"
        if x_label == y_label or x_label not in AXES or y_label not in AXES:
            return f"choose two different axes among {', '.join(AXES)}"
        self._thread = threading.Thread(target=self._run, args=(cfg, x_label, y_label),
                                        name="visservo-gainmap", daemon=True)
        self._thread.start()
        return f"computing a {GRID}x{GRID} map of {x_label} x {y_label} in the background"

    def _run(self, cfg: Config, x_label: str, y_label: str) -> None:
        set_num_threads(1)  # leave a core to the live simulation
        try:
            twin = error_system_of(cfg)
            (xk, xlo, xhi), (yk, ylo, yhi) = AXES[x_label], AXES[y_label]

            def progress(done: int, total: int) -> None:
                self.progress = f"gain map: {done}/{total} rows"

            xs, ys, settle, _ = batch.sweep(twin, f"{xk}={xlo}:{xhi}:{GRID}",
                                            f"{yk}={ylo}:{yhi}:{GRID}", DURATION, 1e-2,
                                            progress)
            self.image = heatmap_image(xs, ys, settle, (x_label, y_label), DURATION)
            never = int((~np.isfinite(settle)).sum())
            self.progress = (f"gain map of {x_label} x {y_label}: {settle.size} runs of "
                             f"{DURATION:g} s, {never} never settle")
            self.seq += 1
        except (ConfigError, ValueError) as exc:
            self.progress = f"gain map failed: {exc}"
