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
def _deriv(w, prm, sw, ref_kind, ref, out):
    """(13)+(14) closed by (15); w = e1, e2, e3, p, xd1, xd2, xd3, s."""
    vs, ws = K.reference_twist(ref_kind, ref, w[7])
    nu_d, om_d = prm[P_RATE] * vs, prm[P_RATE] * ws
    e1, e2, e3, p, xd1, xd2 = w[0], w[1], w[2], w[3], w[4], w[5]
    p_dot = -prm[P_K2] * p - e3 + e2 * xd1 - e1 * xd2
    om = om_d + p
    nu = prm[P_K1] * e1 + prm[P_VD] * K.switch(e1, sw, prm[P_EPS])
    if prm[P_VMAX] > 0.0:
        nu = min(prm[P_VMAX], max(-prm[P_VMAX], nu))
    if prm[P_WMAX] > 0.0:
        om = min(prm[P_WMAX], max(-prm[P_WMAX], om))
    r = K.error_rhs(e1, e2, e3, xd1, xd2, nu, om, nu_d, om_d, prm[P_D])
    out[0], out[1], out[2] = r[0], r[1], r[2]
    out[3] = p_dot
    out[4], out[5], out[6] = r[3], r[4], r[5]
    out[7] = prm[P_RATE]


@njit(cache=True)
def _one_run(prm, sw, ref_kind, ref, dt, n_steps, threshold, final):
    w = np.empty(8)
    w[0], w[1], w[2], w[3] = prm[P_E1], prm[P_E2], prm[P_E3], prm[P_P0]
    w[4], w[5], w[6], w[7] = prm[P_XD1], prm[P_XD2], prm[P_XD3], 0.0
    ks = np.zeros((4, 8))
    tmp = np.empty(8)
    last_above = 0.0
    for i in range(n_steps):
        if not (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] < threshold * threshold):
            last_above = (i + 1) * dt
            if not (abs(w[0]) + abs(w[1]) + abs(w[2]) + abs(w[3]) < 1e6):
                last_above = math.inf
                break
        for stage in range(4):
            a = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0)
            for j in range(8):
                tmp[j] = w[j] + a * dt * ks[stage - 1, j] if stage else w[j]
            _deriv(tmp, prm, sw, ref_kind, ref, ks[stage])
        for j in range(8):
            w[j] += dt / 6.0 * (ks[0, j] + 2.0 * ks[1, j] + 2.0 * ks[2, j] + ks[3, j])
    if not (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] < threshold * threshold):
        last_above = math.inf
    for j in range(4):
        final[j] = w[j]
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
        row_cfg = cfg.replace(**{ys_: {yk: float(yv)}})
        cfgs = [_with(row_cfg, xs_, xk, xv) for xv in xs]
        settle[j], _ = run_batch(cfgs, duration, threshold)
        if progress:
            progress(j + 1, ys.size)
    return xs, ys, settle, (f"{xs_}.{xk}", f"{ys_}.{yk}")


def _with(cfg: Config, section: str, key: str, value: float) -> Config:
    return cfg.replace(**{section: {key: float(value)}})
