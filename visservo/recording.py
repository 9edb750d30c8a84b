"""Teach and repeat (the paper's §2.2): a reference recorded by the fixed camera.

File format (CSV, UTF-8): optional comment lines starting with '#', then a header row
``t,m1,m2,theta`` and one row per camera frame: time in seconds (strictly increasing),
the marker's normalised image coordinates as vision saw them, and the robot's heading
from its angle sensor in radians (continuous, not wrapped). Extra columns are ignored.

Repeat: the recording is resampled on a uniform grid and smoothed (Savitzky-Golay);
the controller is given xd from the recorded image coordinates and heading and omega_d
from the recorded heading — nothing else (the paper's xd, omega_d, and a Vd the user
chooses). The reference's world pose, needed only to draw the ghost and to score the
run, comes from the simulation's own camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from visservo.camera import image_to_world
from visservo.config import CameraConfig, ConfigError, read_text_file

COLUMNS = ("t", "m1", "m2", "theta")
MIN_ROWS = 8
SMOOTH_S = 0.25  # Savitzky-Golay window, seconds


@dataclass(frozen=True)
class Recording:
    t: np.ndarray
    m1: np.ndarray
    m2: np.ndarray
    theta: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def load_recording(path: str | Path) -> Recording:
    """Read and check a recording; a ConfigError names what is wrong."""
    return parse_recording(read_text_file(path, "recording"), f"recording {Path(path)}")


def parse_recording(text: str, source: str = "recording") -> Recording:
    """Check and parse a recording's text; a ConfigError starting with source says why."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{source}: empty (expected a header {','.join(COLUMNS)})")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{source}: header lacks {', '.join(missing)} "
                          f"(expected columns {','.join(COLUMNS)})")
    idx = [header.index(c) for c in COLUMNS]
    rows = []
    for k, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise ConfigError(f"{source}: row {k} has {len(cells)} values, the header "
                              f"{len(header)} (truncated?)")
        try:
            vals = [float(cells[i]) for i in idx]
        except ValueError:
            raise ConfigError(f"{source}: row {k} holds a non-number") from None
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"{source}: row {k} holds NaN or inf")
        rows.append(vals)
    if len(rows) < MIN_ROWS:
        raise ConfigError(f"{source}: {len(rows)} rows; at least {MIN_ROWS} are needed")
    a = np.array(rows)
    if np.any(np.diff(a[:, 0]) <= 0):
        k = int(np.nonzero(np.diff(a[:, 0]) <= 0)[0][0]) + 3
        raise ConfigError(f"{source}: time does not increase at row {k}")
    return Recording(a[:, 0] - a[0, 0], a[:, 1], a[:, 2], a[:, 3])


def recording_text(rec: Recording, note: str = "") -> str:
    """The recording in the file format above (what save_recording writes)."""
    head = "# visservo recording: t (s), m1, m2 (normalised image coordinates), theta (rad)\n"
    if note:
        head += f"# {note}\n"
    table = np.column_stack([rec.t, rec.m1, rec.m2, rec.theta])
    body = "\n".join(",".join(f"{v:.9g}" for v in row) for row in table)
    return head + ",".join(COLUMNS) + "\n" + body + "\n"


def save_recording(path: str | Path, rec: Recording, note: str = "") -> None:
    Path(path).write_text(recording_text(rec, note), encoding="utf-8")


def recording_from_frames(frames: list[tuple[float, ...]], source: str = "teach"
                          ) -> tuple[Recording, str]:
    """A recording from a Stepper's frame_sink (t, status, m1, m2, theta), and a note.

    A reference must not jump, so when the robot left the field of view the longest
    stretch of consecutive frames that saw it is kept, and the note says what was dropped.
    """
    from visservo.loop import MEAS_MEASURED

    seen = np.array([f[1] == MEAS_MEASURED for f in frames], dtype=bool)
    # runs of consecutive seen frames: [start, stop) index pairs
    edges = np.diff(np.concatenate([[0], seen.astype(np.int8), [0]]))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    if starts.size == 0 or (stops - starts).max() < MIN_ROWS:
        raise ConfigError(f"{source}: the camera saw the robot in {int(seen.sum())} frames "
                          f"(at most {int((stops - starts).max(initial=0))} in a row); at "
                          f"least {MIN_ROWS} in a row are needed (drive it inside the field of view)")
    k = int(np.argmax(stops - starts))
    a = np.array(frames[starts[k]:stops[k]], dtype=float)
    note = ""
    if starts.size > 1 or not seen.all():
        note = (f"the robot was out of view in {int((~seen).sum())} of {seen.size} frames: "
                f"kept the longest stretch in view ({a[-1, 0] - a[0, 0]:.1f} s)")
    return Recording(a[:, 0] - a[0, 0], a[:, 2], a[:, 3], a[:, 4]), note


def reference_table(rec: Recording, cam: CameraConfig) -> tuple[float, ...]:
    """The table reference's parameters: n, h, rows of (X, Y, theta, v, omega)."""
    h = float(np.median(np.diff(rec.t)))
    s = np.arange(0.0, rec.t[-1] + 0.5 * h, h)
    m1, m2, th = (np.interp(s, rec.t, a) for a in (rec.m1, rec.m2, rec.theta))
    X, Y = image_to_world(cam, m1, m2)
    win = max(5, int(SMOOTH_S / h) | 1)
    if win >= s.size:
        win = s.size - 1 if s.size % 2 == 0 else s.size
    order = min(3, win - 1)
    smooth = [savgol_filter(a, win, order, mode="interp") for a in (X, Y, th)]
    dX, dY, dth = (savgol_filter(a, win, order, deriv=1, delta=h, mode="interp")
                   for a in (X, Y, th))
    Xs, Ys, ths = smooth
    v = dX * np.cos(ths) + dY * np.sin(ths)
    table = np.column_stack([Xs, Ys, ths, v, dth])
    return (float(s.size), h, *table.ravel().tolist())


def max_speed(params: tuple[float, ...]) -> float:
    """Largest |nu_d| of a table reference: the Vd the recording needs (Assumption 1)."""
    table = np.array(params[2:]).reshape(-1, 5)
    return float(np.max(np.abs(table[:, 3])))


def parse_drive(text: str) -> list[tuple[float, float, float]]:
    """'v,omega,seconds;v,omega,seconds;...' -> segments of constant (v, omega)."""
    segs = []
    for part in [p for p in text.split(";") if p.strip()]:
        try:
            v, w, dur = (float(x) for x in part.split(","))
        except ValueError:
            raise ConfigError(f"--drive {part.strip()!r}: expected v,omega,seconds") from None
        if not all(math.isfinite(x) for x in (v, w, dur)) or dur <= 0 or abs(v) > 5 or abs(w) > 10:
            raise ConfigError(f"--drive {part.strip()!r}: needs finite |v| <= 5 m/s, "
                              "|omega| <= 10 rad/s and seconds > 0")
        segs.append((v, w, dur))
    if not segs:
        raise ConfigError("--drive: give at least one segment v,omega,seconds")
    return segs


def teach(cfg, segments: list[tuple[float, float, float]]) -> tuple[Recording, str]:
    """Drive the robot open loop through the segments from cfg.robot's pose; the camera
    (cfg.vision: noise, quantisation; frame rate sim.control_rate, default 30 Hz) records
    what it sees. As in the web app, if the robot leaves the view the longest stretch in
    view is kept; the note says so (see recording_from_frames)."""
    from visservo.vision import VisionSensor

    cam = cfg.camera
    rate = cfg.sim.control_rate if cfg.sim.control_rate > 0 else 30.0
    sensor = VisionSensor(cfg.vision)
    X, Y, th = cfg.robot.x, cfg.robot.y, cfg.robot.theta
    frames, t = [], 0.0
    for v, w, dur in segments:
        for _ in range(max(1, round(dur * rate))):
            meas = sensor.measure(cam, X, Y, th, t, (v, w))
            frames.append((t, *meas[:4]))
            X, Y, th = _arc(X, Y, th, v, w, 1.0 / rate)
            t += 1.0 / rate
    return recording_from_frames(frames, "teach")


def _arc(X: float, Y: float, th: float, v: float, w: float, dt: float):
    """Exact unicycle (4) motion under constant (v, omega)."""
    if abs(w) < 1e-12:
        return X + v * dt * math.cos(th), Y + v * dt * math.sin(th), th
    th2 = th + w * dt
    r = v / w
    return X + r * (math.sin(th2) - math.sin(th)), Y - r * (math.cos(th2) - math.cos(th)), th2
