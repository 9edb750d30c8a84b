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

from visservo.config import Config

APP_PRESETS = ("figure8", "circle")  # physical presets: they have world poses to show
CONTROL_RATES = {"continuous": 0.0, "30 Hz": 30.0, "60 Hz": 60.0, "120 Hz": 120.0}
SPEEDS = {"×0.25": 0.25, "×0.5": 0.5, "×1": 1.0, "×2": 2.0, "×4": 4.0, "×8": 8.0}
BLANK_IMAGE = np.zeros((480, 640, 3), np.uint8)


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


def rate_label(rate: float) -> str:
    """The control-rate dropdown entry for sim.control_rate (nearest offered value)."""
    return min(CONTROL_RATES, key=lambda k: abs(CONTROL_RATES[k] - rate))


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _plot(gui, title: str, names: tuple[str, ...], colours: tuple[str, ...],
          log: bool = False) -> viser.GuiUplotHandle:
    series = (uplot.Series(label="t (s)"),) + tuple(
        uplot.Series(label=n, stroke=c, width=1.5, scale="y") for n, c in zip(names, colours, strict=True))
    empty = tuple(np.zeros(2, np.float32) + (1.0 if log else 0.0) for _ in range(len(series)))
    scales = {"x": uplot.Scale(time=False, auto=True),
              "y": uplot.Scale(distr=3 if log else 1, auto=True)}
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
    with gui.add_folder("plots (last 60 s)"):
        plot_e = _plot(gui, "e1, e2, e3, p", ("e1", "e2", "e3", "p"),
                       ("#e8590c", "#1c7ed6", "#2f9e44", "#9c36b5"))
        plot_u = _plot(gui, "v (m/s), ω (rad/s)", ("v", "ω"), ("#e8590c", "#1c7ed6"))
        plot_V = _plot(gui, "V (log scale)", ("V",), ("#c92a2a",), log=True)
    return GuiHandles(preset_h, play, pause, step, reset, speed, status, readout, d, theta0,
                      k1, k2, Vd, p0, rate, switch, eps, control_rate, image, plot_e, plot_u,
                      plot_V)


def theta0_for_slider(theta0: float) -> float:
    """θ0 wrapped into the slider's range."""
    return _clip(math.remainder(theta0, 2 * math.pi), -3.14, 3.14)
