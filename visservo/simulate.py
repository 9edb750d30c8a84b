"""Simulations: the paper's error system (mode ``error``) and the physical chain
(world robot -> camera -> chained coordinates -> controller -> robot, mode ``physical``).

``Stepper`` owns a run's state and advances it; ``simulate`` runs a whole config and
returns a ``SimResult`` with every time series.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field

import numpy as np
from numba.core.registry import CPUDispatcher

from visservo import kernels as K
from visservo import loop
from visservo.camera import camera_array, camera_at
from visservo.config import Config
from visservo.controllers import Controller, controller_from_config, lyapunov
from visservo.references import Reference, reference_from_config
from visservo.vision import VisionSensor

MODES = {"error": K.MODE_ERROR, "physical": K.MODE_PHYSICAL}
WORLD_COLUMNS = ("X", "Y", "theta", "Xd", "Yd", "thetad")


def python_loop(law):
    """run_loop and the helpers that call the law, as plain Python functions calling law."""
    g = dict(vars(loop))
    g["builtin_law"] = lambda _kind, obs, z0, z1, prm: law(obs, z0, z1, prm)
    for name in ("command", "rhs", "run_loop"):
        fn = getattr(loop, name).py_func
        g[name] = types.FunctionType(fn.__code__, g, name)
    return g["run_loop"]


def timing(cfg: Config) -> tuple[float, int]:
    """(effective step, steps per control period; 0 = continuous).

    Sample-and-hold needs the control period to be a whole number of steps, so the
    step shrinks to T / ceil(T / dt).
    """
    rate = cfg.sim.control_rate
    if rate <= 0:
        return cfg.sim.dt, 0
    period = 1.0 / rate
    n = max(1, math.ceil(period / cfg.sim.dt - 1e-9))
    return period / n, n


def initial_state(cfg: Config, controller: Controller, ref: Reference) -> np.ndarray:
    """The state vector at t = 0 (layout in kernels: pose or error, z0, z1, phase)."""
    y = np.zeros(K.N_Y)
    if cfg.sim.mode == "physical":
        y[0:3] = cfg.robot.x, cfg.robot.y, cfg.robot.theta
    else:
        y[0:3] = cfg.robot.e1, cfg.robot.e2, cfg.robot.e3
        y[3:6] = reference_chained(cfg, ref, 0.0)
    y[K.Y_Z0], y[K.Y_Z1] = controller.z0
    return y


def reference_chained(cfg: Config, ref: Reference, s: float) -> tuple[float, float, float]:
    """xd at phase s: the reference's world pose through the camera and the transform."""
    X, Y, th, _, _ = ref.sample(s)
    m1, m2 = K.world_to_image(X, Y, camera_array(cfg.camera))
    return K.chained(m1, m2, th, cfg.camera.theta0)


def physical_to_error_state(cfg: Config, y_physical: np.ndarray) -> np.ndarray:
    """The error-mode state with the same e, xd, z and phase as a physical-mode state."""
    ref = reference_from_config(cfg.reference, cfg.camera)
    cam = camera_array(cfg.camera)
    m1, m2 = K.world_to_image(y_physical[0], y_physical[1], cam)
    x = K.chained(m1, m2, y_physical[2], cfg.camera.theta0)
    xd = reference_chained(cfg, ref, y_physical[K.Y_S])
    y = y_physical.copy()
    y[0:3] = np.subtract(x, xd)
    y[3:6] = xd
    return y


@dataclass
class SimResult:
    """Every recorded time series of a run, by column name (see loop.COLUMNS)."""

    config: Config
    data: dict[str, np.ndarray]
    dt: float
    control_period: float
    status: str = "ok"
    message: str = ""
    extra: dict = field(default_factory=dict)
    frames: dict[str, np.ndarray] | None = None  # vision: one entry per camera frame

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def t(self) -> np.ndarray:
        return self.data["t"]

    @property
    def e(self) -> np.ndarray:
        return np.stack([self.data["e1"], self.data["e2"], self.data["e3"]], axis=1)

    @property
    def e_norm(self) -> np.ndarray:
        return np.linalg.norm(self.e, axis=1)

    @property
    def has_world(self) -> bool:
        return self.config.sim.mode == "physical"

    def columns(self) -> list[str]:
        """The columns that carry data in this mode."""
        names = ["t", "e1", "e2", "e3", "p", "v", "omega", "V"]
        names += ["xd1", "xd2", "xd3", "x1", "x2", "x3", "nud", "omegad"]
        if self.has_world:
            names += list(WORLD_COLUMNS) + ["m1", "m2", "md1", "md2"]
        return names


class Stepper:
    """A run in progress: it owns the state and advances it by whole control periods."""

    def __init__(self, cfg: Config, controller: Controller | None = None) -> None:
        self.controller = controller or controller_from_config(cfg.controller, cfg.camera)
        self._law_cfg = (cfg.controller, cfg.camera)
        self.sensor: VisionSensor | None = None
        self.configure(cfg)
        self.y = initial_state(cfg, self.controller, self.reference)
        self.t = 0.0
        self._last_command = (0.0, 0.0)
        # teach (§2.2): when a list, every camera frame's (t, status, m1, m2, theta) lands here
        self.frame_sink: list[tuple[float, ...]] | None = None

    def configure(self, cfg: Config, controller: Controller | None = None) -> None:
        """Take new parameters; the state (pose, p, reference phase, t) carries on."""
        self.cfg = cfg
        if controller is not None:
            self.controller = controller
        elif (cfg.controller, cfg.camera) != self._law_cfg:
            self.controller = controller_from_config(cfg.controller, cfg.camera)
        self._law_cfg = (cfg.controller, cfg.camera)
        self.reference = reference_from_config(cfg.reference, cfg.camera)
        self.dt, self.hold_steps = timing(cfg)
        self.rec_every = max(1, int(cfg.sim.record_dt / self.dt + 1e-9))
        self._cam = camera_array(cfg.camera)
        # the theta0 the transform is told: the paper assumes it known (error 0)
        self.theta0_known = cfg.camera.theta0 + cfg.controller.theta0_hat_error
        self._ref = self.reference.array
        law = self.controller.law
        self._law_kind = K.LAW_CODES.get(law, -1) if isinstance(law, CPUDispatcher) else -1
        if self._law_kind >= 0:
            self._run = loop.run_loop
        elif getattr(self, "_py_law", None) is not law:
            self._py_law, self._run = law, python_loop(law)
        if cfg.vision.measurement != "vision":
            self.sensor = None
        elif self.sensor is None:
            self.sensor = VisionSensor(cfg.vision)
        else:
            self.sensor.configure(cfg.vision)

    def steps_for(self, duration: float) -> int:
        """Steps covering duration, rounded to whole control periods."""
        n = max(0, round(duration / self.dt))
        if self.hold_steps:
            n = self.hold_steps * round(n / self.hold_steps)
        return n

    def advance(self, duration: float) -> tuple[np.ndarray, str]:
        """Run for duration; returns (recorded rows, status) — the last row is the new state.

        Rows are taken every rec_every steps, the first at the current time.
        """
        n = self.steps_for(duration)
        if self.sensor is not None:
            return self._advance_with_vision(n)
        return self._run_steps(n, _TRUTH)

    def _run_steps(self, n: int, meas: np.ndarray) -> tuple[np.ndarray, str]:
        out = np.empty((n // self.rec_every + 1, loop.N_COL))
        c = self.cfg
        n_rows, done, status = self._run(
            MODES[c.sim.mode], self.y, self.t, self.dt, n, self.hold_steps, self.rec_every,
            self._law_kind, self.controller.params, c.controller.v_max,
            c.controller.omega_max, self._cam, self.theta0_known, c.camera.d,
            self.reference.kind, self._ref, c.reference.rate, meas, out)
        self.t += done * self.dt
        return out[:n_rows], ("ok" if status == loop.STATUS_OK else "diverged")

    def _advance_with_vision(self, n: int) -> tuple[np.ndarray, str]:
        """One camera frame per control period: render, detect, then run the period."""
        chunks, status = [], "ok"
        v_col, w_col = loop.COLUMNS.index("v"), loop.COLUMNS.index("omega")
        for _ in range(n // self.hold_steps):
            meas = self.sensor.measure(camera_at(self.cfg.camera, self.t), self.y[0],
                                       self.y[1], self.y[2], self.t, self._last_command)
            if self.frame_sink is not None:
                self.frame_sink.append((self.t, *meas[:4]))
            # the pendant is open loop: vision only records, and cannot stop it when lost
            open_loop = self._law_kind == K.LAW_PENDANT
            rows, status = self._run_steps(self.hold_steps, _TRUTH if open_loop else meas)
            if chunks and len(rows) and rows[0, 0] <= chunks[-1][-1, 0]:
                rows = rows[1:]  # the period's first row repeats the last one
            if len(rows):
                chunks.append(rows)
                self._last_command = (rows[-1, v_col], rows[-1, w_col])
            if status != "ok":
                break
        if not chunks:
            return self._run_steps(0, _TRUTH)
        return np.concatenate(chunks), status


_TRUTH = np.zeros(loop.N_MEAS)


def rows_to_data(rows: np.ndarray) -> dict[str, np.ndarray]:
    data = {name: rows[:, i].copy() for i, name in enumerate(loop.COLUMNS)}
    data["V"] = lyapunov(data["e1"], data["e2"], data["e3"], data["p"])
    return data


def simulate(cfg: Config, controller: Controller | None = None,
             duration: float | None = None) -> SimResult:
    """Run cfg from t = 0 for duration (default cfg.sim.duration)."""
    stepper = Stepper(cfg, controller)
    rows, status = stepper.advance(cfg.sim.duration if duration is None else duration)
    message = "" if status == "ok" else (
        f"the state became non-finite or exceeded {loop.DIVERGENCE_LIMIT:g} "
        f"at t = {stepper.t:.3f} s")
    period = 1.0 / cfg.sim.control_rate if cfg.sim.control_rate > 0 else 0.0
    frames = stepper.sensor.log.arrays() if stepper.sensor is not None else None
    return SimResult(cfg, rows_to_data(rows), stepper.dt, period, status, message,
                     frames=frames)
