"""Many runs of the paper's error system (13)+(14)+(15) at once, for gain maps.

A lean RK4 kernel for the paper law in error mode with continuous control, run in
parallel over runs (numba prange). Each run has its own parameters; the kernel returns
the time after which |e| stays below a threshold (inf: never within the run).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from visservo import kernels as K
from visservo.config import Config, ConfigError
from visservo.controllers import SWITCH_CODES, controller_from_config
from visservo.references import reference_from_config
from visservo.simulate import initial_state, timing

# per-run parameter columns
(P_D, P_K1, P_K2, P_VD, P_EPS, P_VMAX, P_WMAX, P_RATE,
 P_E1, P_E2, P_E3, P_P0, P_XD1, P_XD2, P_XD3) = range(15)
N_P = 15
N_REF = 5


@njit(cache=True, inline="always")
def _deriv(e1, e2, e3, p, xd1, xd2, s, prm, sw, ref_kind, ref):
    """(13)+(14) closed by (15), on scalars: returns the derivatives of
    (e1, e2, e3, p, xd1, xd2); xd3 and the phase s need no state here."""
    vs, ws = K.reference_twist(ref_kind, ref, s)
    nu_d, om_d = prm[P_RATE] * vs, prm[P_RATE] * ws
    p_dot = -prm[P_K2] * p - e3 + e2 * xd1 - e1 * xd2
    om = om_d + p
    nu = prm[P_K1] * e1 + prm[P_VD] * K.switch(e1, sw, prm[P_EPS])
    if prm[P_VMAX] > 0.0:
        nu = min(prm[P_VMAX], max(-prm[P_VMAX], nu))
    if prm[P_WMAX] > 0.0:
        om = min(prm[P_WMAX], max(-prm[P_WMAX], om))
    d = prm[P_D]
    return (-d * (nu - nu_d) + e2 * om + xd2 * (om - om_d), -e1 * om - xd1 * (om - om_d),
            om - om_d, p_dot, -d * nu_d + xd2 * om_d, -xd1 * om_d)


@njit(cache=True)
def _one_run(prm, sw, ref_kind, ref, dt, n_steps, threshold, final):
    e1, e2, e3, p = prm[P_E1], prm[P_E2], prm[P_E3], prm[P_P0]
    xd1, xd2 = prm[P_XD1], prm[P_XD2]
    rate, h = prm[P_RATE], 0.5 * dt
    last_above = 0.0
    th2 = threshold * threshold
    for i in range(n_steps):
        if not (e1 * e1 + e2 * e2 + e3 * e3 < th2):
            last_above = (i + 1) * dt
            if not (abs(e1) + abs(e2) + abs(e3) + abs(p) < 1e6):
                last_above = math.inf
                break
        s = i * dt * rate
        k1 = _deriv(e1, e2, e3, p, xd1, xd2, s, prm, sw, ref_kind, ref)
        k2 = _deriv(e1 + h * k1[0], e2 + h * k1[1], e3 + h * k1[2], p + h * k1[3],
                    xd1 + h * k1[4], xd2 + h * k1[5], s + h * rate, prm, sw, ref_kind, ref)
        k3 = _deriv(e1 + h * k2[0], e2 + h * k2[1], e3 + h * k2[2], p + h * k2[3],
                    xd1 + h * k2[4], xd2 + h * k2[5], s + h * rate, prm, sw, ref_kind, ref)
        k4 = _deriv(e1 + dt * k3[0], e2 + dt * k3[1], e3 + dt * k3[2], p + dt * k3[3],
                    xd1 + dt * k3[4], xd2 + dt * k3[5], s + dt * rate, prm, sw, ref_kind, ref)
        c = dt / 6.0
        e1 += c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        e2 += c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        e3 += c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        p += c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        xd1 += c * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        xd2 += c * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    if not (e1 * e1 + e2 * e2 + e3 * e3 < th2):
        last_above = math.inf
    final[0], final[1], final[2], final[3] = e1, e2, e3, p
    return last_above


@njit(cache=True, parallel=True)
def _run_batch(P, sw, ref_kind, refs, dt, n_steps, threshold, settle, finals):
    for i in prange(P.shape[0]):
        settle[i] = _one_run(P[i], sw, ref_kind, refs[i], dt, n_steps, threshold, finals[i])


def run_params(cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """(per-run parameter row, reference array) of cfg for the batch kernel."""
    if cfg.sim.mode != "error" or cfg.controller.kind != "paper" or cfg.sim.control_rate > 0:
        raise ValueError("the batch kernel runs the paper law in error mode, continuous")
    ref = reference_from_config(cfg.reference, cfg.camera)
    y0 = initial_state(cfg, controller_from_config(cfg.controller), ref)
    c = cfg.controller
    row = np.array([cfg.camera.d, c.k1, c.k2, c.Vd, c.eps, c.v_max, c.omega_max,
                    cfg.reference.rate, y0[0], y0[1], y0[2], c.p0, y0[3], y0[4], y0[5]])
    return row, ref.array


def run_batch(cfgs: list[Config], duration: float, threshold: float = 1e-2
              ) -> tuple[np.ndarray, np.ndarray]:
    """Settle times (inf: never) and final (e1, e2, e3, p) of many error-mode runs.

    All configs must share the switch, the reference kind and the step.
    """
    rows, refs = zip(*(run_params(c) for c in cfgs), strict=True)
    first = cfgs[0]
    sw = SWITCH_CODES[first.controller.switch]
    ref_kind = reference_from_config(first.reference, first.camera).kind
    dt, _ = timing(first)
    P, R = np.array(rows), np.array(refs)
    settle = np.empty(len(cfgs))
    finals = np.empty((len(cfgs), 4))
    _run_batch(P, sw, ref_kind, R, dt, round(duration / dt), threshold, settle, finals)
    return settle, finals


def parse_axis(text: str) -> tuple[str, str, np.ndarray]:
    """'section.key=lo:hi:n' -> (section, key, n values from lo to hi)."""
    name, sep, rng = text.partition("=")
    section, dot, key = name.strip().partition(".")
    parts = rng.split(":")
    if not sep or not dot or len(parts) != 3:
        raise ConfigError(f"sweep axis {text!r}: expected section.key=lo:hi:n, "
                          "e.g. controller.k1=1:100:64")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ConfigError(f"sweep axis {text!r}: lo and hi must be numbers, n an integer") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi or not 2 <= n <= 512:
        raise ConfigError(f"sweep axis {text!r}: needs finite lo < hi and 2 <= n <= 512")
    return section, key, np.linspace(lo, hi, n)


def sweep(cfg: Config, x_axis: str, y_axis: str, duration: float, threshold: float = 1e-2,
          progress=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, str]]:
    """Settle-time map over a grid of two parameters: (xs, ys, settle[ny, nx], names)."""
    if cfg.sim.mode != "error" or cfg.controller.kind != "paper":
        raise ConfigError("sweep runs the paper law on its error system: use --preset paper "
                          "or --set sim.mode=error (controller.kind=paper)")
    xs_, xk, xs = parse_axis(x_axis)
    ys_, yk, ys = parse_axis(y_axis)
    if (xs_, xk) == (ys_, yk):
        raise ConfigError(f"sweep axes must differ (both are {xs_}.{xk})")
    settle = np.empty((ys.size, xs.size))
    for j, yv in enumerate(ys):  # a row at a time, for the progress bar
        row_cfg = _with(cfg, ys_, yk, yv)
        cfgs = [_with(row_cfg, xs_, xk, xv) for xv in xs]
        settle[j], _ = run_batch(cfgs, duration, threshold)
        if progress:
            progress(j + 1, ys.size)
    return xs, ys, settle, (f"{xs_}.{xk}", f"{ys_}.{yk}")


def _with(cfg: Config, section: str, key: str, value: float) -> Config:
    return cfg.replace(**{section: {key: float(value)}})
