"""The simulation thread: it alone owns the Stepper; everyone else sends it commands.

GUI callbacks (viser's thread pool, any number of browsers) only put a new Config
snapshot or a command on a queue; the thread applies them before its next step, so a
slider change takes effect at the next simulation step and the Stepper is never touched
from two threads. Readers get immutable snapshots and copies of the history ring.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from visservo.config import Config
from visservo.controllers import PendantController
from visservo.loop import COLUMNS
from visservo.simulate import Stepper

log = logging.getLogger("visservo.app")

COL = {name: i for i, name in enumerate(COLUMNS)}
TICK_S = 1 / 120  # wall time between advances: finer than the 30 Hz publisher
MAX_WALL_STEP_S = 0.1  # after a stall, do not try to catch up more than this
COMPANION_LAWS = ("kanayama", "adaptive")
HISTORY_ROWS = 6000  # 60 s of recorded rows at the presets' 10 ms
TEACH_RATE = 30.0  # camera frame rate while teaching when the run's camera is continuous
MAX_RECORDING_S = 600.0  # a recording stops by itself after 10 minutes (bounded memory)


def teach_config(cfg: Config) -> Config:
    """What runs while teaching: the camera records at its frame rate through vision."""
    rate = cfg.sim.control_rate if cfg.sim.control_rate > 0 else TEACH_RATE
    return cfg.replace(sim={"control_rate": rate}, vision={"measurement": "vision"})


@dataclass(frozen=True)
class TeachStatus:
    """Teach mode as last published: the pendant's command and the recording so far."""

    nu: float
    omega: float
    recording: bool
    seconds: float  # recorded so far (0 when not recording)
    frames: int


class Ring:
    """A fixed-capacity ring buffer of rows (oldest overwritten)."""

    def __init__(self, capacity: int, width: int) -> None:
        self.buf = np.full((capacity, width), np.nan)
        self.capacity, self.count, self.head = capacity, 0, 0

    def clear(self) -> None:
        self.count, self.head = 0, 0

    def extend(self, rows: np.ndarray) -> None:
        rows = rows[-self.capacity:]
        n = len(rows)
        first = min(n, self.capacity - self.head)
        self.buf[self.head:self.head + first] = rows[:first]
        self.buf[:n - first] = rows[first:]
        self.head = (self.head + n) % self.capacity
        self.count = min(self.capacity, self.count + n)

    def ordered(self) -> np.ndarray:
        """A copy, oldest row first."""
        if self.count < self.capacity:
            return self.buf[:self.count].copy()
        return np.concatenate([self.buf[self.head:], self.buf[:self.head]])


@dataclass(frozen=True)
class Snapshot:
    """The run's state as last published by the simulation thread."""

    seq: int
    t: float
    row: np.ndarray
    playing: bool
    status: str  # "ok", "diverged" or "error" (then the run is paused)
    message: str
    cfg: Config
    run_id: int  # changes on every restart, so views can drop stale trails
    seen_px: tuple[float, float] | None = None  # vision: the centroid the law last used
    lost: bool = False  # vision: the robot is out of view
    companions: dict | None = None  # baseline law -> its last row
    teach: TeachStatus | None = None  # None: the law tracks the reference


class SimThread(threading.Thread):
    """Advances one server-global run at wall time x speed while playing."""

    def __init__(self, cfg: Config, speed: float = 1.0) -> None:
        super().__init__(name="visservo-sim", daemon=True)
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._stop_event = threading.Event()
        self._lock = threading.Lock()
        self._history = Ring(HISTORY_ROWS, len(COLUMNS))
        self.speed = speed
        self.playing = True
        self._run_id = 0
        self._seq = 0
        self.sim_time_played = 0.0  # simulated seconds advanced while playing
        self.compare = False  # run the baseline laws beside the paper's
        self._companions: dict[str, Stepper] = {}
        self._companion_rows: dict[str, np.ndarray] = {}
        self._companion_dist: dict[str, Ring] = {}
        self._teaching = False
        self._recording_t0 = 0.0
        self._finished: list[list[tuple[float, ...]]] = []  # recordings not yet taken
        self._restart(cfg)

    # -- commands, from any thread -------------------------------------------------
    def submit_config(self, cfg: Config) -> None:
        """New parameters; the state carries on (applied before the next step)."""
        self._commands.put(("config", cfg))

    def restart(self, cfg: Config) -> None:
        """Start over from t = 0 with cfg (preset, p(0), reset)."""
        self._commands.put(("restart", cfg))

    def set_compare(self, on: bool) -> None:
        """Run the baselines (kanayama, adaptive) beside the paper's law; restarts."""
        self._commands.put(("compare", bool(on)))

    def companion_distances(self) -> dict[str, np.ndarray]:
        """Per baseline: rows of (t, world distance), oldest first, copies."""
        with self._lock:
            return {law: ring.ordered() for law, ring in self._companion_dist.items()}

    def set_teach(self, on: bool) -> None:
        """Teach mode: the pendant drives the robot from where it is; off: restart."""
        self._commands.put(("teach", bool(on)))

    def drive(self, nu: float, omega: float) -> None:
        """The pendant's command (teach mode only)."""
        self._commands.put(("drive", (float(nu), float(omega))))

    def record(self, on: bool) -> None:
        """Start or stop recording the camera's frames (teach mode only)."""
        self._commands.put(("record", bool(on)))

    def take_recording(self) -> list[tuple[float, ...]] | None:
        """The frames of the last finished recording, once: (t, status, m1, m2, theta)."""
        with self._lock:
            return self._finished.pop(0) if self._finished else None

    def play(self) -> None:
        self._commands.put(("play", None))

    def pause(self) -> None:
        self._commands.put(("pause", None))

    def step(self, seconds: float) -> None:
        """Advance by seconds of simulated time (whole control periods), then pause."""
        self._commands.put(("step", seconds))

    def set_speed(self, speed: float) -> None:
        self._commands.put(("speed", speed))

    def stop(self, timeout: float = 1.0) -> None:
        self._stop_event.set()
        if self.is_alive():
            self.join(timeout)

    # -- reads, from any thread ----------------------------------------------------
    @property
    def config(self) -> Config:
        """The Config the running Stepper uses right now."""
        return self._stepper.cfg

    @property
    def snapshot(self) -> Snapshot:
        return self._snapshot

    def history(self) -> np.ndarray:
        """Recorded rows (columns visservo.loop.COLUMNS), oldest first, a copy."""
        with self._lock:
            return self._history.ordered()

    # -- the thread ----------------------------------------------------------------
    def run(self) -> None:
        last = time.perf_counter()
        while not self._stop_event.is_set():
            try:
                self._apply_commands()
                now = time.perf_counter()
                wall_dt, last = min(now - last, MAX_WALL_STEP_S), now
                if self.playing:
                    self._target += wall_dt * self.speed
                    before = self._stepper.t
                    self._advance_to(self._target)
                    self.sim_time_played += self._stepper.t - before
            except Exception as exc:  # noqa: BLE001 - the thread must not die silently
                log.exception("simulation step failed")
                self._failed(exc)
            self._stop_event.wait(TICK_S)

    def _apply_commands(self) -> None:
        while True:
            try:
                kind, arg = self._commands.get_nowait()
            except queue.Empty:
                return
            if kind == "config":
                self._configure(arg)
                for law, comp in self._companions.items():
                    comp.configure(arg.replace(controller={"kind": law}))
                self._publish()
            elif kind == "compare":
                self.compare = arg
                self._restart(self._stepper.cfg)
            elif kind == "restart":
                self._restart(arg)
            elif kind == "play" and self._status == "ok":
                self.playing, self._target = True, self._stepper.t
                self._publish()
            elif kind == "pause":
                self.playing = False
                self._publish()
            elif kind == "step" and self._status == "ok":
                self.playing = False
                self._advance_to(self._stepper.t + arg)
            elif kind == "speed":
                self.speed = float(arg)
            elif kind == "teach":
                self._set_teach(arg)
            elif kind == "drive" and self._teaching:
                self._stepper.controller = PendantController(*arg)
                self._publish()
            elif kind == "record" and self._teaching:
                self._set_recording(arg)

    def _configure(self, cfg: Config) -> None:
        if self._teaching:
            self._stepper.configure(teach_config(cfg), controller=self._stepper.controller)
        else:
            self._stepper.configure(cfg)

    def _set_teach(self, on: bool) -> None:
        if on == self._teaching:
            return
        cfg = self._stepper.cfg
        if not on:  # back to tracking: the law takes over again from t = 0
            self._set_recording(False)
            self._teaching = False
            self._restart(cfg)
            return
        self._teaching = True
        self._start_companions(cfg)  # clears them: the baselines sit out the teaching
        self._stepper.configure(teach_config(cfg), controller=PendantController())
        self._publish()

    def _set_recording(self, on: bool) -> None:
        st = self._stepper
        if on and st.frame_sink is None:
            st.frame_sink, self._recording_t0 = [], st.t
        elif not on and st.frame_sink is not None:
            with self._lock:
                self._finished = [st.frame_sink]  # only the newest waits to be taken
            st.frame_sink = None
        self._publish()

    def _restart(self, cfg: Config) -> None:
        if getattr(self, "_status", "ok") != "ok":
            self.playing = True  # the run was paused by a divergence, not by the user
        # teaching goes on through a reset or preset, with the pendant's command
        pendant = self._stepper.controller if self._teaching else None
        self._stepper = Stepper(teach_config(cfg) if self._teaching else cfg, pendant)
        self._target = 0.0
        self._status, self._message = "ok", ""
        self._run_id += 1
        rows, _ = self._stepper.advance(0.0)  # the t = 0 row
        with self._lock:
            self._history.clear()
            self._history.extend(rows)
        self._last_row = rows[-1].copy()
        self._start_companions(cfg)
        self._publish()

    def _start_companions(self, cfg: Config) -> None:
        self._companions, self._companion_rows = {}, {}
        with self._lock:
            self._companion_dist = {}
        if not self.compare or self._teaching:
            return
        for law in COMPANION_LAWS:
            comp = Stepper(cfg.replace(controller={"kind": law}))
            rows, _ = comp.advance(0.0)
            self._companions[law], self._companion_rows[law] = comp, rows[-1].copy()
            with self._lock:
                self._companion_dist[law] = Ring(HISTORY_ROWS, 2)

    def _advance_companions(self) -> None:
        """Each baseline to the paper law's time; one that diverges is dropped, with a note."""
        for law, comp in list(self._companions.items()):
            rows, status = comp.advance(self._stepper.t - comp.t)
            if status != "ok" or not np.isfinite(rows).all():
                del self._companions[law]
                self._message = f"the {law} baseline diverged and was removed"
                continue
            if len(rows) > 1:
                self._companion_rows[law] = rows[-1].copy()
                dist = np.hypot(rows[1:, COL["X"]] - rows[1:, COL["Xd"]],
                                rows[1:, COL["Y"]] - rows[1:, COL["Yd"]])
                with self._lock:
                    self._companion_dist[law].extend(np.column_stack([rows[1:, 0], dist]))

    def _advance_to(self, target: float) -> None:
        st = self._stepper
        if target - st.t < 0.5 * st.dt * max(1, st.hold_steps):
            return  # less than what advance() would round up to one period
        rows, status = st.advance(target - st.t)
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():  # keep non-finite rows out of the history, scene and plots
            rows, status = rows[:int(np.argmin(finite))], "diverged"
        if len(rows) > 1:
            with self._lock:
                self._history.extend(rows[1:])  # rows[0] repeats the previous last row
            self._last_row = rows[-1].copy()
        if self._companions:
            self._advance_companions()
        sink = st.frame_sink
        if sink is not None and st.t - self._recording_t0 >= MAX_RECORDING_S:
            self._set_recording(False)
            self._message = f"the recording stopped by itself after {MAX_RECORDING_S:g} s"
        if status != "ok" or not np.isfinite(st.y).all():
            self._diverged()
        self._publish()

    def _diverged(self) -> None:
        self.playing = False
        self._status = "diverged"
        self._message = (f"the simulation diverged at t = {self._stepper.t:.3f} s (the state "
                         f"became non-finite or too large); paused - change a value and "
                         f"press reset")

    def _failed(self, exc: Exception) -> None:
        """An unexpected exception in the loop: pause and say so; reset recovers."""
        self.playing = False
        self._status = "error"
        self._message = (f"internal error in the simulation ({type(exc).__name__}: "
                         f"{str(exc)[:200]}); paused - press reset")
        try:
            self._publish()
        except Exception:  # noqa: BLE001 - e.g. no Stepper yet: keep the old snapshot
            log.exception("could not publish the failure")

    def _publish(self) -> None:
        self._seq += 1
        seen, lost = None, False
        sensor = self._stepper.sensor
        if sensor is not None and sensor.log.t:
            seen, lost = sensor.log.seen_px[-1], sensor.lost
        self._snapshot = Snapshot(self._seq, self._stepper.t, self._last_row, self.playing,
                                  self._status, self._message, self._stepper.cfg,
                                  self._run_id, seen, lost, dict(self._companion_rows),
                                  self._teach_status())

    def _teach_status(self) -> TeachStatus | None:
        if not self._teaching:
            return None
        st = self._stepper
        nu, omega = (float(x) for x in st.controller.params[:2])
        sink = st.frame_sink
        seconds = st.t - self._recording_t0 if sink is not None else 0.0
        return TeachStatus(nu, omega, sink is not None, seconds, len(sink or ()))


def world_distance(row: np.ndarray) -> float:
    """Distance between the robot and the reference robot on the floor, m."""
    return math.hypot(row[COL["X"]] - row[COL["Xd"]], row[COL["Y"]] - row[COL["Yd"]])
