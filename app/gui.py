"""The control panel, built in one function that returns every handle.

No behaviour lives here: app.demo wires the callbacks, so the layout can be read (and
changed) in one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import viser
from viser import uplot

from app.gainmap import AXES
from visservo.config import Config

APP_PRESETS = ("figure8", "circle")  # physical presets: they have world poses to show
CONTROL_RATES = {"continuous": 0.0, "30 Hz": 30.0, "60 Hz": 60.0, "120 Hz": 120.0}
SPEEDS = {"×0.25": 0.25, "×0.5": 0.5, "×1": 1.0, "×2": 2.0, "×4": 4.0, "×8": 8.0}
BLANK_IMAGE = np.zeros((480, 640, 3), np.uint8)
# the teach pendant: button -> (hotkey, what it does); steps in app.demo.PENDANT_STEP
PENDANT = {"◀": ("A", "left"), "▲": ("W", "faster"), "■": ("X", "stop"),
           "▼": ("S", "slower"), "▶": ("D", "right")}
DRIVE_V_MAX, DRIVE_OMEGA_MAX = 0.5, 2.0
TEACH_NOTE = (
    "The paper's §2.2: an operator drives the robot while the fixed camera records. Switch "
    "teach mode on, drive with the keys **W/S** (faster, slower), **A/D** (turn left, right), "
    "**X** (stop) or the buttons, and record. The camera records at its frame rate through "
    "vision (the noise set under *vision in the loop*; 30 Hz if the control is continuous). "
    "*Repeat* then tracks the recording from t = 0.")


@dataclass
class GuiHandles:
    preset: viser.GuiDropdownHandle
    play: viser.GuiButtonHandle
    pause: viser.GuiButtonHandle
    step: viser.GuiButtonHandle
    reset: viser.GuiButtonHandle
    speed: viser.GuiDropdownHandle
    status: viser.GuiMarkdownHandle
    readout: viser.GuiMarkdownHandle
    d: viser.GuiSliderHandle
    theta0: viser.GuiSliderHandle
    k1: viser.GuiSliderHandle
    k2: viser.GuiSliderHandle
    Vd: viser.GuiSliderHandle
    p0: viser.GuiNumberHandle
    rate: viser.GuiSliderHandle
    switch: viser.GuiDropdownHandle
    eps: viser.GuiNumberHandle
    control_rate: viser.GuiDropdownHandle
    image: viser.GuiImageHandle
    plot_e: viser.GuiUplotHandle
    plot_u: viser.GuiUplotHandle
    plot_V: viser.GuiUplotHandle
    # vision in the loop
    measurement: viser.GuiDropdownHandle
    latency: viser.GuiSliderHandle
    pixel_noise: viser.GuiSliderHandle
    quantize: viser.GuiCheckboxHandle
    theta_noise: viser.GuiSliderHandle
    eps_bound: viser.GuiMarkdownHandle
    # breaking the assumptions
    theta0_error: viser.GuiSliderHandle
    alpha_ratio: viser.GuiSliderHandle
    d_amplitude: viser.GuiSliderHandle
    d_period: viser.GuiSliderHandle
    on_origin: viser.GuiCheckboxHandle
    oc1: viser.GuiSliderHandle
    oc2: viser.GuiSliderHandle
    # exports (browser downloads; nothing is written on the server)
    download_csv: viser.GuiButtonHandle
    download_toml: viser.GuiButtonHandle
    download_png: viser.GuiButtonHandle
    # baselines beside the paper's law
    compare: viser.GuiCheckboxHandle
    d_hat_scale: viser.GuiSliderHandle
    plot_dist: viser.GuiUplotHandle
    # gain map (error system of the current setup, computed in the background)
    map_x: viser.GuiDropdownHandle
    map_y: viser.GuiDropdownHandle
    map_run: viser.GuiButtonHandle
    map_status: viser.GuiMarkdownHandle
    map_image: viser.GuiImageHandle
    # teach and repeat (§2.2)
    teach: viser.GuiCheckboxHandle
    pendant: viser.GuiButtonGroupHandle
    drive_v: viser.GuiSliderHandle
    drive_omega: viser.GuiSliderHandle
    record: viser.GuiButtonHandle
    stop_record: viser.GuiButtonHandle
    teach_status: viser.GuiMarkdownHandle
    repeat: viser.GuiButtonHandle
    download_recording: viser.GuiButtonHandle
    upload_recording: viser.GuiUploadButtonHandle
    keys: dict[str, viser.CommandHandle]  # pendant action -> its hotkey command
    # more exports
    download_json: viser.GuiButtonHandle
    download_video: viser.GuiButtonHandle
    download_figures: viser.GuiButtonHandle


ASSUMPTIONS_NOTE = (
    "The paper assumes θ0 **known**, α1 = α2 = d **constant**, |νd| ≤ Vd (Assumption 1) "
    "and ẋd1 not tending to 0 (Assumption 2: the path must not be a circle around the "
    "floor point seen at the image origin). Each control below breaks one of them; "
    "Vd and the reference speed above break Assumption 1.")


def rate_label(rate: float) -> str:
    """The control-rate dropdown entry for sim.control_rate (nearest offered value)."""
    return min(CONTROL_RATES, key=lambda k: abs(CONTROL_RATES[k] - rate))


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _plot(gui, title: str, names: tuple[str, ...], colours: tuple[str, ...]
          ) -> viser.GuiUplotHandle:
    series = (uplot.Series(label="t (s)"),) + tuple(
        uplot.Series(label=n, stroke=c, width=1.5, scale="y") for n, c in zip(names, colours, strict=True))
    empty = tuple(np.zeros(2, np.float32) for _ in range(len(series)))
    scales = {"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True)}
    return gui.add_uplot(data=empty, series=series, title=title, scales=scales,
                         aspect=1.6)


def build_gui(server: viser.ViserServer, cfg: Config, preset: str) -> GuiHandles:
    """Every control, readout, image and plot, with values taken from cfg."""
    gui = server.gui
    c, k, r = cfg.camera, cfg.controller, cfg.reference
    status = gui.add_markdown("**running**")
    readout = gui.add_markdown("t = 0 s")
    image = gui.add_image(BLANK_IMAGE, label="what the ceiling camera sees", format="jpeg",
                          jpeg_quality=50)
    with gui.add_folder("run"):
        preset_h = gui.add_dropdown(
            "preset", APP_PRESETS, initial_value=preset if preset in APP_PRESETS else "figure8",
            hint="restarts the run. The 'paper' preset (error mode, no world poses) is "
                 "CLI-only: visservo run --preset paper")
        play = gui.add_button("play", hint="run at wall time × simulation speed")
        pause = gui.add_button("pause")
        step = gui.add_button("step", hint="pause and advance 50 ms of simulated time")
        reset = gui.add_button("reset", hint="restart from t = 0 with the current values")
        speed = gui.add_dropdown("simulation speed", tuple(SPEEDS), initial_value="×1")
    with gui.add_folder("camera (unknown to the controller)"):
        d = gui.add_slider("d", 0.2, 1.0, 0.01, _clip(round(c.d, 2), 0.2, 1.0),
                           hint="d = 1/H per metre: the camera is H = 1/d m above C")
        theta0 = gui.add_slider("θ0", -3.14, 3.14, 0.01, _clip(round(c.theta0, 2), -3.14, 3.14),
                                hint="rad, world X axis to image u axis")
    with gui.add_folder("controller (15)"):
        k1 = gui.add_slider("k1", 0.1, 20.0, 0.1, _clip(k.k1, 0.1, 20.0), hint="gain on e1 in ν")
        k2 = gui.add_slider("k2", 0.1, 10.0, 0.1, _clip(k.k2, 0.1, 10.0), hint="damping of p")
        Vd = gui.add_slider("Vd", 0.0, 2.0, 0.05, _clip(k.Vd, 0.0, 2.0),
                            hint="known bound on |νd| (Assumption 1)")
        p0 = gui.add_number("p(0)", k.p0, step=0.1,
                            hint="initial state of the dynamic law: restarts the run")
        switch = gui.add_dropdown("switch", ("sgn", "sat", "tanh"), initial_value=k.switch)
        eps = gui.add_number("ε", k.eps, step=0.001, hint="boundary layer of sat/tanh (> 0)")
        control_rate = gui.add_dropdown("control rate", tuple(CONTROL_RATES),
                                        initial_value=rate_label(cfg.sim.control_rate),
                                        hint="continuous, or sample-and-hold at camera rate")
    with gui.add_folder("reference"):
        rate = gui.add_slider("reference speed", 0.25, 4.0, 0.05, _clip(r.rate, 0.25, 4.0),
                              hint="time scale of the reference: ×2 runs it twice as fast")
    teach_h = _teach_folder(gui)
    v = cfg.vision
    with gui.add_folder("vision in the loop", expand_by_default=False):
        measurement = gui.add_dropdown(
            "measurement", ("truth", "vision"), initial_value=v.measurement,
            hint="vision: the robot is found in the camera frame (needs a control rate: "
                 "the frame rate)")
        latency = gui.add_slider("latency (frames)", 0, 5, 1, min(v.latency_frames, 5))
        pixel_noise = gui.add_slider("pixel noise σ (px)", 0.0, 5.0, 0.1,
                                     _clip(v.pixel_noise, 0.0, 5.0))
        quantize = gui.add_checkbox("whole pixels", v.quantize)
        theta_noise = gui.add_slider("θ sensor noise σ (rad)", 0.0, 0.1, 0.005,
                                     _clip(v.theta_noise, 0.0, 0.1))
        eps_bound = gui.add_markdown("")
    with gui.add_folder("break the assumptions", expand_by_default=False):
        gui.add_markdown(ASSUMPTIONS_NOTE)
        theta0_error = gui.add_slider("θ0 error δ (rad)", -0.5, 0.5, 0.01,
                                      _clip(k.theta0_hat_error, -0.5, 0.5),
                                      hint="the transform uses θ0 + δ")
        alpha_ratio = gui.add_slider("α2/α1", 0.5, 1.5, 0.01, _clip(c.alpha_ratio, 0.5, 1.5))
        d_amplitude = gui.add_slider("d(t) amplitude", 0.0, 0.5, 0.01,
                                     _clip(c.d_amplitude, 0.0, 0.5),
                                     hint="the camera moves up and down: d(1 + a sin 2πt/T)")
        d_period = gui.add_slider("d(t) period (s)", 2.0, 30.0, 0.5,
                                  _clip(c.d_period, 2.0, 30.0))
        on_origin = gui.add_checkbox("path on the image origin", r.on_image_origin,
                                     hint="centre the path on the floor point seen at O1")
        oc1 = gui.add_slider("Oc u (where O1 lies)", -1.0, 1.5, 0.01, _clip(c.oc1, -1.0, 1.5),
                             hint="the optical axis in the image frame: moves the image "
                                  "origin O1 on the floor (transients change, not the limit)")
        oc2 = gui.add_slider("Oc v", -1.0, 1.5, 0.01, _clip(c.oc2, -1.0, 1.5))
    with gui.add_folder("export", expand_by_default=False):
        download_csv = gui.add_button("download run (CSV)", hint="the last 60 s, every column")
        download_toml = gui.add_button("download settings (TOML)",
                                       hint="visservo run --config takes it back")
        download_png = gui.add_button("download camera image (PNG)")
        download_json = gui.add_button("download summary (JSON)",
                                       hint="headline figures of the last 60 s and the settings")
        download_video = gui.add_button("download camera video (MP4)",
                                        hint="the camera view of the last 60 s, 25 frames/s")
        download_figures = gui.add_button("download figures (ZIP of PNG)",
                                          hint="errors, inputs, V and paths of the last 60 s")
    with gui.add_folder("baselines", expand_by_default=False):
        compare = gui.add_checkbox("compare with baselines", False,
                                   hint="restarts with Kanayama (red) and the adaptive law "
                                        "(green) beside the paper's law (orange)")
        gui.add_markdown("Kanayama et al. 1990 needs the world pose: it back-projects the "
                         "image through an **assumed** camera d̂; the adaptive law learns 1/d.")
        d_hat_scale = gui.add_slider("Kanayama d̂/d", 0.5, 2.0, 0.05,
                                     _clip(k.d_hat_scale, 0.5, 2.0),
                                     hint="1: a calibrated camera")
    with gui.add_folder("gain map", expand_by_default=False):
        map_x = gui.add_dropdown("map x", tuple(AXES), initial_value="k1")
        map_y = gui.add_dropdown("map y", tuple(AXES), initial_value="k2")
        map_run = gui.add_button("compute map", hint="24 x 24 runs of the error system of the "
                                                     "current setup, in the background")
        map_status = gui.add_markdown("time after which |e| stays below 1e-2")
        map_image = gui.add_image(np.full((380, 390, 3), 255, np.uint8), label="gain map",
                                  format="png")
    with gui.add_folder("plots (last 60 s)"):
        plot_e = _plot(gui, "e1, e2, e3, p", ("e1", "e2", "e3", "p"),
                       ("#e8590c", "#1c7ed6", "#2f9e44", "#9c36b5"))
        plot_u = _plot(gui, "v (m/s), ω (rad/s)", ("v", "ω"), ("#e8590c", "#1c7ed6"))
        # log10 V on a linear axis: uPlot labels a log axis of small values "0"
        plot_V = _plot(gui, "log10 V (V: the Lyapunov function)", ("log10 V",), ("#c92a2a",))
        plot_dist = _plot(gui, "world distance to the reference (m)",
                          ("paper", "kanayama", "adaptive"), ("#e8590c", "#d62828", "#2f9e44"))
    return GuiHandles(preset_h, play, pause, step, reset, speed, status, readout, d, theta0,
                      k1, k2, Vd, p0, rate, switch, eps, control_rate, image, plot_e, plot_u,
                      plot_V, measurement, latency, pixel_noise, quantize, theta_noise,
                      eps_bound, theta0_error, alpha_ratio, d_amplitude, d_period, on_origin,
                      oc1, oc2,
                      download_csv, download_toml, download_png, compare, d_hat_scale,
                      plot_dist, map_x, map_y, map_run, map_status, map_image, **teach_h,
                      download_json=download_json, download_video=download_video,
                      download_figures=download_figures)


def _teach_folder(gui) -> dict:
    """Teach and repeat: the pendant, its hotkeys, recording, repeat, load and save."""
    with gui.add_folder("teach and repeat", expand_by_default=False):
        gui.add_markdown(TEACH_NOTE)
        h = {"teach": gui.add_checkbox("teach mode (drive by hand)", False,
                                       hint="the pendant drives the robot from where it is; "
                                            "off: the law tracks again from t = 0")}
        h["pendant"] = gui.add_button_group(
            "pendant", tuple(PENDANT), hint="keys: A left, W faster, X stop, S slower, D right")
        h["drive_v"] = gui.add_slider("pendant v (m/s)", -DRIVE_V_MAX, DRIVE_V_MAX, 0.01, 0.0)
        h["drive_omega"] = gui.add_slider("pendant ω (rad/s)", -DRIVE_OMEGA_MAX,
                                          DRIVE_OMEGA_MAX, 0.05, 0.0)
        h["record"] = gui.add_button("start recording", hint="teach mode only")
        h["stop_record"] = gui.add_button("stop recording",
                                          hint="saves it on the server and keeps it for repeat")
        h["teach_status"] = gui.add_markdown("no recording yet")
        h["repeat"] = gui.add_button("repeat: track the recording",
                                     hint="the recording becomes the reference; restarts")
        h["download_recording"] = gui.add_button("download recording (CSV)")
        h["upload_recording"] = gui.add_upload_button(
            "load a recording (CSV)", mime_type="text/csv",
            hint="columns t,m1,m2,theta (visservo teach writes them)")
    h["keys"] = {action: gui.add_command(f"pendant: {action}", hotkey=key,
                                         description="teach mode: drive the robot")
                 for key, action in PENDANT.values()}
    return h


def theta0_for_slider(theta0: float) -> float:
    """θ0 wrapped into the slider's range."""
    return _clip(math.remainder(theta0, 2 * math.pi), -3.14, 3.14)
