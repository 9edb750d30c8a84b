"""The live demonstrator: one viser server, one server-global run, one publisher.

Threads: viser's (event loop + callback pool), the simulation thread (owns the Stepper)
and the publisher here, which reads snapshots and pushes them to viser at ~30 Hz; the
camera image, trails, readouts and plots go out at lower rates to keep each browser
well under 0.5 MB/s. Every browser sees the same run because GUI handles are global.
"""

from __future__ import annotations

import functools
import gc
import io
import json
import logging
import math
import re
import tempfile
import threading
import time
import zipfile
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import viser

from app import guard, memory
from app import scene as sc
from app.gainmap import GainMap
from app.gui import (
    CONTROL_RATES,
    DRIVE_OMEGA_MAX,
    DRIVE_V_MAX,
    PENDANT,
    SPEEDS,
    GuiHandles,
    build_gui,
    rate_label,
    theta0_for_slider,
)
from app.sim_thread import COL, SimThread, world_distance
from visservo import config, report
from visservo import recording as rec_io
from visservo.camera import camera_at, world_to_image
from visservo.config import Config, ConfigError
from visservo.controllers import lyapunov
from visservo.loop import COLUMNS
from visservo.references import lap_time, path_points, reference_from_config
from visservo.render import CameraView, background, render_camera_view
from visservo.simulate import SimResult, rows_to_data, timing
from visservo.vision import stability_bound_eps

log = logging.getLogger("visservo.app")

SCENE_HZ = 31.0  # a little over 30 so jitter does not drop the rate below it
IMAGE_HZ = 16.0  # >= 15 Hz; each 640x480 JPEG is ~20 KB, the biggest cost
SLOW_HZ = 2.0  # trails, readouts, status
PLOT_HZ = 2.0
FRUSTUM_HZ = 2.0  # faster textures never show in the browser (viser-notes)
PLOT_POINTS = 300
TRAIL_SECONDS = 15.0
TRAIL_POINTS = 200
STEP_S = 0.05
MESSAGE_SECONDS = 15.0  # how long a rejection message stays in the status line
PENDANT_STEP = {"faster": (0.05, 0.0), "slower": (-0.05, 0.0), "left": (0.0, 0.25),
                "right": (0.0, -0.25)}  # per key press (a held key repeats)
GC_PERIOD_S = 10.0  # full collections free dead connections before they pile up (issue 7)
MAX_UPLOAD_BYTES = 4 << 20  # a 10-minute recording at 30 Hz is about 0.7 MB


@dataclass
class Stats:
    """Counters of what the publisher sent, for --headless and the benchmark."""

    started: float = field(default_factory=time.perf_counter)
    scene_frames: int = 0
    images: int = 0
    frustum_images: int = 0
    plots: int = 0
    # bounded: a lesson-long run must not grow memory (issue 7)
    render_ms: deque[float] = field(default_factory=lambda: deque(maxlen=2000))

    def summary(self, sim_time: float, speed: float) -> dict[str, float]:
        wall = time.perf_counter() - self.started
        ms = np.array(self.render_ms or [math.nan])
        return {"wall_s": wall, "scene_fps": self.scene_frames / wall,
                "images_per_s": self.images / wall,
                "frustum_images_per_s": self.frustum_images / wall,
                "plots_per_s": self.plots / wall, "sim_s": sim_time,
                "sim_over_wall": sim_time / wall, "speed": speed,
                "render_ms_median": float(np.median(ms)),
                "render_ms_p95": float(np.percentile(ms, 95))}


# (handle attribute, config section, key, GUI value -> config value, config -> GUI value)
PARAMS: tuple[tuple[str, str, str, Callable[[Any], Any], Callable[[Config], Any]], ...] = (
    ("d", "camera", "d", float, lambda c: round(c.camera.d, 2)),
    ("theta0", "camera", "theta0", float, lambda c: theta0_for_slider(c.camera.theta0)),
    ("k1", "controller", "k1", float, lambda c: c.controller.k1),
    ("k2", "controller", "k2", float, lambda c: c.controller.k2),
    ("Vd", "controller", "Vd", float, lambda c: c.controller.Vd),
    ("switch", "controller", "switch", str, lambda c: c.controller.switch),
    ("eps", "controller", "eps", float, lambda c: c.controller.eps),
    ("rate", "reference", "rate", float, lambda c: c.reference.rate),
    ("control_rate", "sim", "control_rate", lambda v: CONTROL_RATES[v],
     lambda c: rate_label(c.sim.control_rate)),
    ("p0", "controller", "p0", float, lambda c: c.controller.p0),
    ("measurement", "vision", "measurement", str, lambda c: c.vision.measurement),
    ("latency", "vision", "latency_frames", int, lambda c: min(c.vision.latency_frames, 5)),
    ("pixel_noise", "vision", "pixel_noise", float, lambda c: min(c.vision.pixel_noise, 5.0)),
    ("quantize", "vision", "quantize", bool, lambda c: c.vision.quantize),
    ("theta_noise", "vision", "theta_noise", float, lambda c: min(c.vision.theta_noise, 0.1)),
    ("theta0_error", "controller", "theta0_hat_error", float,
     lambda c: max(-0.5, min(0.5, c.controller.theta0_hat_error))),
    ("alpha_ratio", "camera", "alpha_ratio", float,
     lambda c: max(0.5, min(1.5, c.camera.alpha_ratio))),
    ("d_amplitude", "camera", "d_amplitude", float, lambda c: min(c.camera.d_amplitude, 0.5)),
    ("d_period", "camera", "d_period", float, lambda c: max(2.0, min(30.0, c.camera.d_period))),
    ("on_origin", "reference", "on_image_origin", bool, lambda c: c.reference.on_image_origin),
    ("oc1", "camera", "oc1", float, lambda c: max(-1.0, min(1.5, c.camera.oc1))),
    ("oc2", "camera", "oc2", float, lambda c: max(-1.0, min(1.5, c.camera.oc2))),
    ("d_hat_scale", "controller", "d_hat_scale", float,
     lambda c: max(0.5, min(2.0, c.controller.d_hat_scale))),
)
RESTARTS = {"p0"}


def _guarded(fn: Callable) -> Callable:
    """A callback that never raises into viser: errors go to the log and the status."""
    @functools.wraps(fn)
    def wrapper(self: Demo, *args: Any) -> None:
        try:
            fn(self, *args)
        except Exception as exc:  # noqa: BLE001 - the server must survive any callback
            log.exception("callback %s failed", fn.__name__)
            self.say(f"internal error in {fn.__name__}: {exc}")
    return wrapper


class Demo:
    """The app: build with a Config, start(), stop()."""

    def __init__(self, cfg: Config, preset: str = "figure8", host: str = "127.0.0.1",
                 port: int = 8080, verbose: bool = False, out_dir: str | Path | None = None
                 ) -> None:
        if cfg.sim.mode != "physical":
            raise ConfigError("the web app shows world poses and needs sim.mode = physical; "
                              "run the 'paper' preset (error mode) with: visservo run --preset "
                              "paper --out DIR")
        self.cfg = cfg  # the config in force on the GUI side (the sim gets copies)
        # recordings are saved here under names the server chooses, never a browser's
        self.out_dir = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="visservo-"))
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.recording: tuple[rec_io.Recording, Path] | None = None  # the last one, for repeat
        # one heavy export at a time: pyplot is not thread-safe, and 30 browsers asking
        # for a video at once must not starve the simulation
        self._export_lock = threading.Lock()
        self._lock = threading.RLock()
        self._syncing = False
        self._message, self._message_until = "", 0.0
        self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        self.gui: GuiHandles = build_gui(self.server, cfg, preset)
        guard.install(self.server, self.say)  # refuse hostile values before viser applies them
        self.scene = sc.build_static(self.server)
        # close enough that the robots are recognisable, high enough to see the camera
        self.server.initial_camera.position = (1.9, -2.7, 2.1)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.5)
        self.sim = SimThread(cfg)
        self.gainmap = GainMap()
        self.stats = Stats()
        self._stop = threading.Event()
        self._publisher = threading.Thread(target=self._publish_loop, name="visservo-publish",
                                           daemon=True)
        self._drawn: dict[str, Any] = {}
        self._wire()

    @property
    def port(self) -> int:
        return self.server.get_port()

    def start(self, freeze_gc: bool = False) -> None:
        """Start the simulation, the publisher and the collector of dead connections.

        freeze_gc (what `visservo serve` does): gc.freeze() what exists now, so each
        periodic full collection only walks what came later (ms instead of ~60 ms)."""
        self.stats = Stats()
        self.sim.start()
        self._publisher.start()
        self._frozen = freeze_gc
        self._collector = memory.start_collector(self._stop, GC_PERIOD_S, trim=True,
                                                 freeze=freeze_gc)

    def stop(self) -> None:
        self._stop.set()
        if self._publisher.is_alive():
            self._publisher.join(1.0)
        self.sim.stop(1.0)
        self.server.stop()
        collector = getattr(self, "_collector", None)
        if collector is not None:
            collector.join(1.0)
            if self._frozen:
                gc.unfreeze()

    # -- GUI -> simulation --------------------------------------------------------------
    def _wire(self) -> None:
        g = self.gui
        for attr, section, key, to_cfg, _ in PARAMS:
            handle = getattr(g, attr)
            handle.on_update(functools.partial(self._on_param, attr, section, key, to_cfg))
        g.preset.on_update(self._on_preset)
        g.play.on_click(lambda _e: self._on_button("play"))
        g.pause.on_click(lambda _e: self._on_button("pause"))
        g.step.on_click(lambda _e: self._on_button("step"))
        g.reset.on_click(lambda _e: self._on_button("reset"))
        g.speed.on_update(lambda _e: self._on_button("speed"))
        g.download_csv.on_click(self._download_csv)
        g.download_toml.on_click(self._download_toml)
        g.download_png.on_click(self._download_png)
        g.map_run.on_click(self._on_map)
        g.compare.on_update(self._on_compare)
        g.download_json.on_click(self._download_json)
        g.download_video.on_click(self._download_video)
        g.download_figures.on_click(self._download_figures)
        self._wire_teach()

    # -- teach and repeat (§2.2) ----------------------------------------------------------
    def _wire_teach(self) -> None:
        g = self.gui
        g.teach.on_update(self._on_teach)
        g.pendant.on_click(lambda e: self._pendant(PENDANT.get(e.target.value, ("", ""))[1]))
        for action, command in g.keys.items():
            command.on_trigger(functools.partial(lambda a, _e: self._pendant(a), action))
        g.drive_v.on_update(self._on_drive)
        g.drive_omega.on_update(self._on_drive)
        g.record.on_click(self._on_record)
        g.stop_record.on_click(self._on_record)
        g.repeat.on_click(self._on_repeat)
        g.download_recording.on_click(self._download_recording)
        g.upload_recording.on_upload(self._on_upload)

    @_guarded
    def _on_teach(self, _event) -> None:
        if self._syncing:
            return
        on = self.gui.teach.value
        self._set_pendant(0.0, 0.0)
        self.sim.set_teach(on)
        if on:
            self.sim.play()
            self.say("teach mode: drive with W/A/S/D (X stops) or the pendant buttons, "
                     "then start recording")
        else:
            self.say("teach mode off: the law tracks the reference again from t = 0")

    @_guarded
    def _pendant(self, action: str) -> None:
        if not self.gui.teach.value:
            self.say("switch teach mode on (folder 'teach and repeat') to drive the robot")
            return
        dv, dw = PENDANT_STEP.get(action, (0.0, 0.0))
        if action == "stop":
            self._set_pendant(0.0, 0.0)
        else:
            self._set_pendant(self.gui.drive_v.value + dv, self.gui.drive_omega.value + dw)

    def _set_pendant(self, v: float, omega: float) -> None:
        """Move the pendant sliders; their callback sends the command."""
        self.gui.drive_v.value = round(min(max(v, -DRIVE_V_MAX), DRIVE_V_MAX), 2)
        self.gui.drive_omega.value = round(min(max(omega, -DRIVE_OMEGA_MAX), DRIVE_OMEGA_MAX), 2)
        self.sim.drive(self.gui.drive_v.value, self.gui.drive_omega.value)

    @_guarded
    def _on_drive(self, _event) -> None:
        self.sim.drive(self.gui.drive_v.value, self.gui.drive_omega.value)

    @_guarded
    def _on_record(self, event) -> None:
        start = event.target is self.gui.record
        if not self.gui.teach.value:
            self.say("switch teach mode on first: recording is part of teaching")
            return
        self.sim.record(start)
        self.say("recording: the camera's frames are kept" if start else
                 "recording stopped")

    def _take_recording(self) -> None:
        """A finished recording from the simulation thread: check it, save it, keep it."""
        frames = self.sim.take_recording()
        if frames is None:
            return
        try:
            rec, dropped = rec_io.recording_from_frames(frames, "recording")
        except ConfigError as exc:
            self.say(f"not saved: {exc}")
            return
        cam = self.sim.config.camera
        note = (f"taught in the web app ({len(rec.t)} frames); camera d = {cam.d:g}, "
                f"theta0 = {cam.theta0:g}" + (f"; {dropped}" if dropped else ""))
        self._keep_recording(rec, "teach", note)
        self.say(f"recorded {rec.duration:.1f} s ({len(rec.t)} frames)"
                 + (f"; {dropped}" if dropped else "")
                 + f": saved as {self.recording[1]}; press 'repeat' to track it")

    def _keep_recording(self, rec: rec_io.Recording, kind: str, note: str) -> None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.out_dir / f"{kind}-{stamp}.csv"
        n = 1
        while path.exists():
            n += 1
            path = self.out_dir / f"{kind}-{stamp}-{n}.csv"
        rec_io.save_recording(path, rec, note)
        self.recording = (rec, path)

    def recording_text(self) -> str:
        """The last recording, as its file holds it."""
        rec, path = self.recording
        return path.read_text(encoding="utf-8")

    def recording_vd_needed(self) -> float:
        """The Vd that Assumption 1 asks of the last recording at the current settings."""
        rec, _ = self.recording
        table = rec_io.reference_table(rec, self.cfg.camera)
        return rec_io.max_speed(table) * self.cfg.reference.rate

    @_guarded
    def _on_repeat(self, event) -> None:
        if self.recording is None:
            self.say("nothing to repeat: record (teach mode) or load a recording first")
            return
        with self._lock:
            try:
                new = self.cfg.replace(reference={"kind": "recorded",
                                                  "file": str(self.recording[1])})
            except ConfigError as exc:
                self.say(f"rejected: {exc}")
                return
            self.cfg = new
            if self.gui.teach.value:
                self._syncing = True
                try:
                    self.gui.teach.value = False
                finally:
                    self._syncing = False
                self._set_pendant(0.0, 0.0)
                self.sim.set_teach(False)
            self.sim.restart(new)
            self.sim.play()
        need, vd = self.recording_vd_needed(), new.controller.Vd
        verdict = ("Assumption 1 holds" if vd >= need else
                   "**Assumption 1 fails: raise Vd**")
        self.say(f"repeat: tracking {self.recording[1].name} from t = 0; it needs "
                 f"Vd ≥ {need:.3g} m/s, Vd = {vd:g}: {verdict}")

    @_guarded
    def _download_recording(self, event) -> None:
        if self.recording is None:
            self.say("no recording yet: record one in teach mode, or load one")
            return
        self._send(event, self.recording[1].name, self.recording_text().encode())

    @_guarded
    def _on_upload(self, event) -> None:
        up = event.target.value
        shown = re.sub(r"[^\w.\- ]", "_", str(up.name))[:60] or "the file"  # only displayed
        if len(up.content) > MAX_UPLOAD_BYTES:
            self.say(f"rejected: {shown} is {len(up.content) >> 10} KB; a recording may have "
                     f"at most {MAX_UPLOAD_BYTES >> 20} MB")
            return
        try:
            rec = rec_io.parse_recording(up.content.decode("utf-8"), f"recording {shown}")
            rec_io.reference_table(rec, self.cfg.camera)
        except UnicodeDecodeError:
            self.say(f"rejected: recording {shown} is not UTF-8 text (a CSV t,m1,m2,theta)")
            return
        except ConfigError as exc:
            self.say(f"rejected: {exc}")
            return
        self._keep_recording(rec, "loaded", f"loaded in the web app from {shown}")
        self.say(f"loaded {shown}: {rec.duration:.1f} s, {len(rec.t)} frames; press "
                 f"'repeat' to track it")

    def _teach_text(self, snap) -> str:
        parts = []
        t = snap.teach
        if t is not None:
            parts.append(f"**teaching**: v = {t.nu:.2f} m/s, ω = {t.omega:.2f} rad/s")
            if t.recording:
                parts.append(f"● **recording** {t.seconds:.1f} s, {t.frames} frames")
        if self.recording is not None:
            rec, path = self.recording
            parts.append(f"last recording: {path.name}, {rec.duration:.1f} s, "
                         f"{len(rec.t)} frames; needs Vd ≥ {self.recording_vd_needed():.3g} m/s")
        if snap.cfg.reference.kind == "recorded" and t is None:
            parts.append(f"tracking {Path(snap.cfg.reference.file).name}")
        return "  \n".join(parts) or "no recording yet"

    @_guarded
    def _on_compare(self, _event) -> None:
        self.sim.set_compare(self.gui.compare.value)
        for frame in self.scene.baselines.values():
            frame.visible = self.gui.compare.value
        self.say("baselines " + ("on" if self.gui.compare.value else "off")
                 + ": restarted from t = 0")

    @_guarded
    def _on_map(self, _event) -> None:
        self.gui.map_status.content = self.gainmap.start(self.cfg, self.gui.map_x.value,
                                                          self.gui.map_y.value)

    # -- exports: sent to the browser that asked; no path from a browser is ever used ----
    @_guarded
    def _download_csv(self, event) -> None:
        hist = self.sim.history()
        buf = io.StringIO()
        np.savetxt(buf, hist, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")
        self._send(event, "visservo_run.csv", buf.getvalue().encode())

    @_guarded
    def _download_toml(self, event) -> None:
        self._send(event, "visservo_settings.toml", config.to_toml(self.cfg).encode())

    @_guarded
    def _download_png(self, event) -> None:
        img = self._drawn.get("last_image")
        if img is None:
            self.say("no camera image yet")
            return
        ok, png = cv2.imencode(".png", img[:, :, ::-1])
        self._send(event, "visservo_camera.png", png.tobytes())

    def history_result(self) -> SimResult | None:
        """The last 60 s as a SimResult (what the CLI's reports take), or None if too short."""
        hist = self.sim.history()
        if len(hist) < 2:
            return None
        cfg = self.sim.config
        dt, _ = timing(cfg)
        period = 1.0 / cfg.sim.control_rate if cfg.sim.control_rate > 0 else 0.0
        return SimResult(cfg, rows_to_data(hist), dt, period)

    @_guarded
    def _download_json(self, event) -> None:
        res = self.history_result()
        if res is None:
            self.say("nothing to export yet")
            return
        s = report.summary(res)
        s["t_start"] = float(res.t[0])
        self._send(event, "visservo_summary.json", (json.dumps(s, indent=2) + "\n").encode())

    @_guarded
    def _download_video(self, event) -> None:
        self._heavy_export(event, "visservo_camera.mp4", "rendering the camera video…",
                           lambda res, tmp: report.write_video(res, tmp / "camera.mp4")
                           .read_bytes())

    @_guarded
    def _download_figures(self, event) -> None:
        def figures_zip(res: SimResult, tmp: Path) -> bytes:
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w") as zf:
                for path in report.write_figures(res, tmp):
                    zf.write(path, path.name)
            return buf.getvalue()

        self._heavy_export(event, "visservo_figures.zip", "", figures_zip)

    def _heavy_export(self, event, name: str, note: str,
                      make: Callable[[SimResult, Path], bytes]) -> None:
        """make(the last 60 s, a scratch folder) -> the file's bytes, one export at a time."""
        res = self.history_result()
        if res is None:
            self.say("nothing to export yet")
            return
        if not self._export_lock.acquire(blocking=False):
            self.say("another video or figure export is being made: try again in a moment")
            return
        try:
            if note:
                self.say(note)
            with tempfile.TemporaryDirectory(prefix="visservo-export-") as tmp:
                self._send(event, name, make(res, Path(tmp)))
        finally:
            self._export_lock.release()

    def _send(self, event, name: str, content: bytes) -> None:
        if event is None or event.client is None:
            return  # set from Python: there is no browser to send it to
        event.client.send_file_download(name, content)
        self.say(f"sent {name} ({len(content) / 1024:.0f} KB) to your browser")

    @_guarded
    def _on_param(self, attr: str, section: str, key: str, to_cfg: Callable, _event) -> None:
        with self._lock:
            if self._syncing:
                return  # our own revert or preset sync, not a user change
            handle = getattr(self.gui, attr)
            try:
                new = self.cfg.replace(**{section: {key: to_cfg(handle.value)}})
            except (ConfigError, KeyError, TypeError, ValueError) as exc:
                self.say(f"rejected: {exc}")
                self._show_in_force(_event, only=attr)  # back to the value in force
                return
            self.cfg = new
            self._show_in_force(_event, only=attr)  # e.g. rounded: show what is in force
            if attr in RESTARTS:
                self.sim.restart(new)
                self.say(f"{attr} changed: restarted from t = 0")
            else:
                self.sim.submit_config(new)

    @_guarded
    def _on_preset(self, event=None) -> None:
        with self._lock:
            if self._syncing:
                return
            name = self.gui.preset.value
            try:
                self.cfg = config.load(name)
            except ConfigError as exc:
                self.say(f"rejected: {exc}")
                return
            self.sim.restart(self.cfg)
            self._show_in_force(event)
            self.say(f"preset {name}: restarted from t = 0")

    @_guarded
    def _on_button(self, what: str) -> None:
        with self._lock:
            if what == "play":
                self.sim.play()
            elif what == "pause":
                self.sim.pause()
            elif what == "step":
                self.sim.step(STEP_S)
            elif what == "reset":
                self.sim.restart(self.cfg)
            elif what == "speed":
                self.sim.set_speed(SPEEDS[self.gui.speed.value])

    def _show_in_force(self, event, only: str | None = None) -> None:
        """_sync_handles, run on viser's event loop for a browser's change (issue 7).

        viser applies browsers' values on its event loop, and our callbacks run later in
        its thread pool; writing the controls from the pool could interleave with a second
        browser's change and leave the browsers showing a value that is not in force.
        On the loop, every write is ordered with viser's, and the value shown is read
        from self.cfg when the write runs, so the last write is always the value in force.
        """
        if event is None or event.client is None:  # from Python: synchronous, as before
            self._sync_handles(only)
            return

        def on_loop() -> None:
            try:
                with self._lock:
                    self._sync_handles(only)
            except Exception:  # noqa: BLE001 - never raise into viser's event loop
                log.exception("showing the values in force failed")
        self.server._websock_server._background_event_loop.call_soon_threadsafe(on_loop)

    def _sync_handles(self, only: str | None = None) -> None:
        """Show the config in force in the controls without treating it as user input."""
        self._syncing = True
        try:
            for attr, _s, _k, _t, from_cfg in PARAMS:
                if only is None or attr == only:
                    getattr(self.gui, attr).value = from_cfg(self.cfg)
        finally:
            self._syncing = False

    def say(self, text: str) -> None:
        """A message for the status line (kept for MESSAGE_SECONDS)."""
        self._message = text
        self._message_until = time.perf_counter() + MESSAGE_SECONDS
        self._update_status()

    @property
    def message(self) -> str:
        return self._message

    # -- simulation -> viser --------------------------------------------------------------
    def _publish_loop(self) -> None:
        period, last_seq = 1.0 / SCENE_HZ, -1
        due = dict.fromkeys(("image", "slow", "plot", "frustum"), 0.0)
        rates = {"image": IMAGE_HZ, "slow": SLOW_HZ, "plot": PLOT_HZ, "frustum": FRUSTUM_HZ}
        next_tick = time.perf_counter()
        while not self._stop.is_set():
            try:
                snap = self.sim.snapshot
                self._sync_static(snap.cfg)
                if snap.seq != last_seq:
                    last_seq = snap.seq
                    self._publish_poses(snap)
                now = time.perf_counter()
                for job in [j for j, t in due.items() if now >= t]:
                    # accumulate, so 20 Hz on 30 Hz ticks averages 20 Hz (not 15)
                    due[job] = max(due[job] + 1.0 / rates[job], now - period)
                    getattr(self, f"_publish_{job}")(snap)
            except Exception:  # noqa: BLE001 - keep publishing whatever one update did
                log.exception("publisher step failed")
            next_tick += period
            delay = next_tick - time.perf_counter()
            if delay < 0:
                next_tick, delay = time.perf_counter(), 0.0  # behind: skip, do not burst
            self._stop.wait(delay)

    def _sync_static(self, cfg: Config) -> None:
        """Rebuild the camera and path nodes when their parameters change."""
        if self._drawn.get("camera") != cfg.camera:
            self._drawn["camera"] = cfg.camera
            sc.update_camera(self.server, self.scene, cfg.camera, self._drawn.get("small"))
        key = (cfg.reference, cfg.camera)
        if self._drawn.get("reference") != key:
            self._drawn["reference"] = key
            sc.update_path(self.server, cfg)
            ref = reference_from_config(cfg.reference, cfg.camera)
            lap = lap_time(ref)
            xy = path_points(ref, lap if math.isfinite(lap) else 20.0, 300)
            self._drawn["path_xy"] = xy
            self._drawn["path_m"] = np.stack(world_to_image(cfg.camera, xy[:, 0], xy[:, 1]), 1)

    def _publish_poses(self, snap) -> None:
        row, teaching = snap.row, snap.teach is not None
        with self.server.atomic():
            if self.scene.ghost.visible == teaching:  # no reference while teaching
                self.scene.ghost.visible = self.scene.error_line.visible = not teaching
            sc.set_pose(self.scene.robot, row[COL["X"]], row[COL["Y"]], row[COL["theta"]])
            sc.set_pose(self.scene.ghost, row[COL["Xd"]], row[COL["Yd"]], row[COL["thetad"]])
            seg = np.array([[[row[COL["X"]], row[COL["Y"]], 0.08],
                             [row[COL["Xd"]], row[COL["Yd"]], 0.08]]], np.float32)
            if np.isfinite(seg).all():
                self.scene.error_line.points = seg
            if snap.cfg.camera.d_amplitude:  # the camera moves up and down
                sc.move_camera(self.scene, camera_at(snap.cfg.camera, snap.t))
            for law, brow in (self.sim.snapshot.companions or {}).items():
                sc.set_pose(self.scene.baselines[law], brow[COL["X"]], brow[COL["Y"]],
                            brow[COL["theta"]])
        self.stats.scene_frames += 1

    def _trail_rows(self) -> np.ndarray:
        hist = self.sim.history()
        n = int(TRAIL_SECONDS / max(self.sim.config.sim.record_dt, 1e-3))
        tail = hist[-n:]
        return tail[:: max(1, math.ceil(len(tail) / TRAIL_POINTS))]

    def _camera_image(self, snap) -> np.ndarray:
        row, cam = snap.row, camera_at(snap.cfg.camera, snap.t)  # d(t): the camera moves
        path_m = self._drawn["path_m"]
        if cam.d_amplitude:
            xy = self._drawn["path_xy"]
            path_m = np.stack(world_to_image(cam, xy[:, 0], xy[:, 1]), 1)
        tr = self._trail_rows()
        view = CameraView(
            robot=(row[COL["m1"]], row[COL["m2"]], row[COL["x3"]]),
            ghost=(row[COL["md1"]], row[COL["md2"]], row[COL["xd3"]]),
            robot_trail=tr[:, [COL["m1"], COL["m2"]]], ghost_trail=tr[:, [COL["md1"], COL["md2"]]],
            path=path_m, t=snap.t, e_norm=_e_norm(row),
            detected_px=snap.seen_px, lost=snap.lost)
        if snap.teach is not None:  # no reference while teaching
            label = (f"REC {snap.teach.seconds:5.1f} s" if snap.teach.recording else
                     "TEACH (pendant)")
            view = replace(view, ghost=None, ghost_trail=view.ghost_trail[:0],
                           teach_label=label)
        t0 = time.perf_counter()
        img = render_camera_view(cam, view, background(cam, view.path))
        self.stats.render_ms.append(1e3 * (time.perf_counter() - t0))
        return img

    def _publish_image(self, snap) -> None:
        if self._drawn.get("image_seq") == snap.seq:
            return  # nothing moved: do not re-send the same picture
        self._drawn["image_seq"] = snap.seq
        img = self._camera_image(snap)
        self._drawn["last_image"] = img
        self.gui.image.image = img
        self.stats.images += 1

    def _publish_frustum(self, snap) -> None:
        img = self._drawn.get("last_image")
        if img is None or self.scene.frustum is None or self._drawn.get("frustum_seq") == snap.seq:
            return
        self._drawn["frustum_seq"] = snap.seq
        small = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2),
                           interpolation=cv2.INTER_AREA)  # a texture: half size is plenty
        self._drawn["small"] = small
        self.scene.frustum.image = small
        self.stats.frustum_images += 1

    def _publish_slow(self, snap) -> None:
        tr = self._trail_rows()
        if self._drawn.get("trail_seq") != snap.seq:
            self._drawn["trail_seq"] = snap.seq
            with self.server.atomic():
                ghost = tr[:, [COL["Xd"], COL["Yd"]]]
                sc.update_trails(self.server, tr[:, [COL["X"], COL["Y"]]],
                                 ghost[:0] if snap.teach is not None else ghost)
        row = snap.row
        self.gui.readout.content = (
            f"**t** = {snap.t:.2f} s &nbsp; **|e|** = {_e_norm(row):.3g} &nbsp; "
            f"**V** = {_lyap(row):.3g} &nbsp; **distance** = {100 * world_distance(row):.2f} cm")
        self._update_status()
        self.gui.eps_bound.content = eps_bound_text(snap.cfg)
        self._take_recording()
        self.gui.teach_status.content = self._teach_text(snap)
        self._publish_map()

    def _publish_map(self) -> None:
        if self.gainmap.busy or self._drawn.get("map_seq") != self.gainmap.seq:
            self.gui.map_status.content = self.gainmap.progress
        if self.gainmap.image is not None and self._drawn.get("map_seq") != self.gainmap.seq:
            self._drawn["map_seq"] = self.gainmap.seq
            self.gui.map_image.image = self.gainmap.image

    def _update_status(self) -> None:
        snap = self.sim.snapshot
        if snap.status != "ok":
            text = f"**paused:** {snap.message}"
        else:
            text = "**running**" if snap.playing else "**paused**"
        if snap.lost:
            text += " — **robot out of view**: it holds its last command, then stops until seen"
        if self._message and time.perf_counter() < self._message_until:
            text += f"  \n{self._message}"
        self.gui.status.content = text

    def _publish_plot(self, snap) -> None:
        if self._drawn.get("plot_seq") == snap.seq:
            return
        self._drawn["plot_seq"] = snap.seq
        h = self.sim.history()
        h = h[:: max(1, math.ceil(len(h) / PLOT_POINTS))]
        if len(h) < 2:
            return
        col = {n: h[:, COL[n]].astype(np.float32) for n in ("t", "e1", "e2", "e3", "p", "v",
                                                            "omega")}
        V = np.log10(np.maximum(_lyap(h.T), 1e-12)).astype(np.float32)
        self.gui.plot_e.data = (col["t"], col["e1"], col["e2"], col["e3"], col["p"])
        self.gui.plot_u.data = (col["t"], col["v"], col["omega"])
        self.gui.plot_V.data = (col["t"], V)
        self.gui.plot_dist.data = self._distance_plot(h)
        self.stats.plots += 1

    def _distance_plot(self, h: np.ndarray) -> tuple[np.ndarray, ...]:
        """World distance of each law on the paper law's time grid (NaN: not running)."""
        t = h[:, COL["t"]]
        series = [np.hypot(h[:, COL["X"]] - h[:, COL["Xd"]], h[:, COL["Y"]] - h[:, COL["Yd"]])]
        comps = self.sim.companion_distances()
        for law in ("kanayama", "adaptive"):
            d = comps.get(law)
            if d is None or len(d) < 2:
                series.append(np.full_like(t, np.nan))
            else:
                series.append(np.interp(t, d[:, 0], d[:, 1], left=np.nan, right=np.nan))
        return tuple(a.astype(np.float32) for a in (t, *series))


def eps_bound_text(cfg: Config) -> str:
    """The sat stability bound of model.md §4 for the current settings, as a sentence."""
    c = cfg.controller
    if cfg.sim.control_rate <= 0 or c.switch != "sat":
        return "With sat and a camera rate, ε must exceed a bound: choose both to see it."
    bound = stability_bound_eps(cfg.camera.d, c.Vd, c.k1, 1.0 / cfg.sim.control_rate)
    verdict = "above: stable" if c.eps > bound else "**below: the sampled loop chatters**"
    return (f"sat at {cfg.sim.control_rate:g} Hz is stable only for ε > d·Vd·T/(2 − d·k1·T) "
            f"= {bound:.2g} (true d, which the law is not told); ε = {c.eps:g} is {verdict}.")


def _e_norm(row: np.ndarray) -> float:
    return float(math.sqrt(row[COL["e1"]] ** 2 + row[COL["e2"]] ** 2 + row[COL["e3"]] ** 2))


def _lyap(cols: np.ndarray) -> Any:
    """The paper's V of a row, or of columns (rows transposed)."""
    return lyapunov(*(cols[COL[n]] for n in ("e1", "e2", "e3", "p")))
