"""Scalar numerical kernels: camera (1), chained coordinates, error system (13)/(14), law (15).

Every function here is a pure function of floats (and small float arrays), compiled
with numba so that the same source serves the readable Python loop and the fast one.
Frames: ``X, Y`` world metres; ``m`` normalised image coordinates (right-handed image
frame); ``x`` the image-frame chained coordinates of model.md §2.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

jit = njit(cache=True)
# for the closed loop's per-stage helpers: a call per RK4 stage costs more than the work
jit_inline = njit(cache=True, inline="always")

# switch kinds for s(e1) in (15)
SGN, SAT, TANH = 0, 1, 2
# reference kinds
REF_CONSTANT, REF_CIRCLE, REF_FIGURE8, REF_TABLE = 0, 1, 2, 3
# simulation modes
MODE_ERROR, MODE_PHYSICAL = 0, 1

# Layout of the observation array handed to a control law: only what the camera,
# the angle sensor and the reference image sequence give (never d, never nu_d).
OBS_T, OBS_E1, OBS_E2, OBS_E3, OBS_XD1, OBS_XD2, OBS_XD3, OBS_WD = range(8)
OBS_M1, OBS_M2, OBS_MD1, OBS_MD2, OBS_THETA, OBS_THETAD = range(8, 14)
# rho_d: the reference's speed in the image along its heading (d nu_d when alpha1 = alpha2
# = d), which the reference image sequence gives; the paper's law does not use it.
OBS_RHOD = 14
N_OBS = 15

# Camera parameter array: alpha1, alpha2, theta0, px, py, oc1, oc2, cos theta0, sin theta0,
# and a time-varying depth: d(t) = d (1 + amplitude sin(2 pi t / period)).
CAM_A1, CAM_A2, CAM_TH0, CAM_PX, CAM_PY, CAM_OC1, CAM_OC2, CAM_C0, CAM_S0 = range(9)
CAM_DAMP, CAM_DPER = 9, 10
N_CAM = 11


@jit
def depth_factor(cam: np.ndarray, t: float) -> float:
    """d(t) / d for a camera moving up and down (1 for a fixed camera)."""
    if cam[CAM_DAMP] == 0.0:
        return 1.0
    return 1.0 + cam[CAM_DAMP] * math.sin(2.0 * math.pi * t / cam[CAM_DPER])

# State vector layout (length 9). Physical mode: X, Y, theta in 0..2.
# Error mode: e1, e2, e3, xd1, xd2, xd3 in 0..5. Both: controller state z0, z1 and
# the reference phase s (seconds of reference time) at 6, 7, 8.
Y_Z0, Y_Z1, Y_S = 6, 7, 8
N_Y = 9


@jit
def rot(a: float, x: float, y: float) -> tuple[float, float]:
    """R(a) [x, y] with R(a) = [[cos a, sin a], [-sin a, cos a]] (eq. 2)."""
    c, s = math.cos(a), math.sin(a)
    return c * x + s * y, -s * x + c * y


@jit
def world_to_image(X: float, Y: float, cam: np.ndarray) -> tuple[float, float]:
    """Eq. (1): m = diag(a1, a2) R(theta0) ([X, Y] - [px, py]) + Oc."""
    dx, dy = X - cam[CAM_PX], Y - cam[CAM_PY]
    c, s = cam[CAM_C0], cam[CAM_S0]
    u, v = c * dx + s * dy, -s * dx + c * dy
    return cam[CAM_A1] * u + cam[CAM_OC1], cam[CAM_A2] * v + cam[CAM_OC2]


@jit
def image_to_world(m1: float, m2: float, cam: np.ndarray) -> tuple[float, float]:
    """Inverse of eq. (1)."""
    u = (m1 - cam[CAM_OC1]) / cam[CAM_A1]
    v = (m2 - cam[CAM_OC2]) / cam[CAM_A2]
    dx, dy = rot(-cam[CAM_TH0], u, v)
    return dx + cam[CAM_PX], dy + cam[CAM_PY]


@jit
def chained(m1: float, m2: float, theta: float, theta0: float) -> tuple[float, float, float]:
    """x = -R(theta - theta0) m, x3 = theta - theta0 (eq. 11 with its sign corrected)."""
    phi = theta - theta0
    a, b = rot(phi, m1, m2)
    return -a, -b, phi


@jit
def unchained(x1: float, x2: float, x3: float) -> tuple[float, float]:
    """Image coordinates m from chained ones: m = -R(x3)^T x."""
    a, b = rot(-x3, x1, x2)
    return -a, -b


@jit
def switch(e1: float, kind: int, eps: float) -> float:
    """s(e1) in (15): sgn (the paper), sat(e1/eps) or tanh(e1/eps)."""
    if kind == SGN:
        if e1 > 0.0:
            return 1.0
        if e1 < 0.0:
            return -1.0
        return 0.0
    if kind == SAT:
        r = e1 / eps
        return min(1.0, max(-1.0, r))
    return math.tanh(e1 / eps)


# Paper law parameter array: k1, k2, Vd, switch kind, eps
PAPER_K1, PAPER_K2, PAPER_VD, PAPER_SW, PAPER_EPS = range(5)


@jit
def paper_law(obs: np.ndarray, z0: float, z1: float, prm: np.ndarray):
    """The dynamic controller (15). z0 = p; z1 unused.

    p' = -k2 p - e3 + e2 xd1 - e1 xd2,  omega = omega_d + p,  nu = k1 e1 + Vd s(e1).
    Returns (nu, omega, p', 0).
    """
    e1, e2, e3 = obs[OBS_E1], obs[OBS_E2], obs[OBS_E3]
    p = z0
    p_dot = -prm[PAPER_K2] * p - e3 + e2 * obs[OBS_XD1] - e1 * obs[OBS_XD2]
    omega = obs[OBS_WD] + p
    nu = prm[PAPER_K1] * e1 + prm[PAPER_VD] * switch(e1, int(prm[PAPER_SW]), prm[PAPER_EPS])
    return nu, omega, p_dot, 0.0


@jit
def error_rhs(e1, e2, e3, xd1, xd2, nu, omega, nu_d, omega_d, d):
    """Error system (14) and the reference's chained kinematics (13), corrected.

    Returns (e1', e2', e3', xd1', xd2', xd3').
    """
    de1 = -d * (nu - nu_d) + e2 * omega + xd2 * (omega - omega_d)
    de2 = -e1 * omega - xd1 * (omega - omega_d)
    de3 = omega - omega_d
    dxd1 = -d * nu_d + xd2 * omega_d  # (13): the paper prints x2 for xd2
    dxd2 = -xd1 * omega_d
    return de1, de2, de3, dxd1, dxd2, omega_d


@jit
def figure8_heading(dX: float, dY: float) -> float:
    """Continuous heading along the lemniscate: its range is centred on -pi/2."""
    return math.atan2(dX, -dY) - 0.5 * math.pi


@jit
def table_sample(prm: np.ndarray, s: float):
    n, h = int(prm[0]), prm[1]
    q = max(0.0, s / h)
    i = min(int(q), n - 1)
    if i >= n - 1:
        b = 2 + 5 * (n - 1)
        return prm[b], prm[b + 1], prm[b + 2], 0.0, 0.0
    f = q - i
    a = 2 + 5 * i
    out0 = prm[a] + f * (prm[a + 5] - prm[a])
    out1 = prm[a + 1] + f * (prm[a + 6] - prm[a + 1])
    out2 = prm[a + 2] + f * (prm[a + 7] - prm[a + 2])
    out3 = prm[a + 3] + f * (prm[a + 8] - prm[a + 3])
    out4 = prm[a + 4] + f * (prm[a + 9] - prm[a + 4])
    return out0, out1, out2, out3, out4


@jit
def reference_twist(kind: int, prm: np.ndarray, s: float) -> tuple[float, float]:
    """(nu_d, omega_d) per unit phase at phase s, without the pose (cheap for arcs)."""
    if kind == REF_CONSTANT:
        return prm[3], prm[4]
    if kind == REF_CIRCLE:
        return prm[3], prm[3] / prm[2]
    _, _, _, v, w = reference_sample(kind, prm, s)  # figure8, table
    return v, w


@jit
def reference_sample(kind: int, prm: np.ndarray, s: float):
    """World pose and per-unit-phase velocities of a reference at phase s.

    constant: prm = X0, Y0, theta0, v, omega (an arc or a line from a start pose)
    circle:   prm = cx, cy, R, v, phase0 (counter-clockwise)
    figure8:  prm = cx, cy, ax, ay, period; X = cx + ax sin(W s), Y = cy + ay sin(2 W s)
    table:    prm = n, h, then n rows of (X, Y, theta, v, omega) at s = 0, h, 2h, ...,
              linearly interpolated; after the last row the reference stands still.
    Returns (X, Y, theta, v, omega), theta continuous in s.
    """
    if kind == REF_TABLE:
        return table_sample(prm, s)
    if kind == REF_CONSTANT:
        x0, y0, th0, v, w = prm[0], prm[1], prm[2], prm[3], prm[4]
        th = th0 + w * s
        if abs(w) < 1e-12:
            return x0 + v * s * math.cos(th0), y0 + v * s * math.sin(th0), th, v, w
        r = v / w
        return (x0 + r * (math.sin(th) - math.sin(th0)),
                y0 - r * (math.cos(th) - math.cos(th0)), th, v, w)
    if kind == REF_CIRCLE:
        cx, cy, rad, v, ph0 = prm[0], prm[1], prm[2], prm[3], prm[4]
        w = v / rad
        ph = ph0 + w * s
        return cx + rad * math.cos(ph), cy + rad * math.sin(ph), ph + 0.5 * math.pi, v, w
    cx, cy, ax, ay, period = prm[0], prm[1], prm[2], prm[3], prm[4]
    W = 2.0 * math.pi / period
    c1, s1 = math.cos(W * s), math.sin(W * s)
    c2, s2 = 2.0 * c1 * c1 - 1.0, 2.0 * s1 * c1
    dX, dY = ax * W * c1, 2.0 * ay * W * c2
    ddX, ddY = -ax * W * W * s1, -4.0 * ay * W * W * s2
    v = math.sqrt(dX * dX + dY * dY)
    w = (dX * ddY - dY * ddX) / (v * v)
    return cx + ax * s1, cy + ay * s2, figure8_heading(dX, dY), v, w


# Kanayama et al. 1990 parameter array: Kx, Ky, Ktheta, then the ASSUMED camera
# d_hat, theta0_hat, px, py, oc1, oc2 used to back-project the image to the world.
KAN_KX, KAN_KY, KAN_KTH, KAN_D, KAN_TH0, KAN_PX, KAN_PY, KAN_OC1, KAN_OC2 = range(9)


@jit
def assumed_world(m1: float, m2: float, prm: np.ndarray) -> tuple[float, float]:
    """Back-projection of m through the assumed camera (d_hat, theta0_hat)."""
    u, v = (m1 - prm[KAN_OC1]) / prm[KAN_D], (m2 - prm[KAN_OC2]) / prm[KAN_D]
    dx, dy = rot(-prm[KAN_TH0], u, v)
    return dx + prm[KAN_PX], dy + prm[KAN_PY]


@jit
def kanayama_law(obs: np.ndarray, z0: float, z1: float, prm: np.ndarray):
    """Kanayama et al. (1990) on world poses estimated through an assumed calibration.

    xe, ye: the reference in the robot frame; v = vr cos(th_e) + Kx xe,
    w = wr + vr (Ky ye + Kth sin(th_e)); vr = rho_d / d_hat. No state.
    """
    X, Y = assumed_world(obs[OBS_M1], obs[OBS_M2], prm)
    Xr, Yr = assumed_world(obs[OBS_MD1], obs[OBS_MD2], prm)
    th = obs[OBS_THETA]
    c, s = math.cos(th), math.sin(th)
    xe = c * (Xr - X) + s * (Yr - Y)
    ye = -s * (Xr - X) + c * (Yr - Y)
    the = obs[OBS_THETAD] - th
    vr = obs[OBS_RHOD] / prm[KAN_D]
    v = vr * math.cos(the) + prm[KAN_KX] * xe
    w = obs[OBS_WD] + vr * (prm[KAN_KY] * ye + prm[KAN_KTH] * math.sin(the))
    return v, w, 0.0, 0.0


# adaptive law parameter array: k1, k2, gamma
ADA_K1, ADA_K2, ADA_GAMMA = range(3)


@jit
def adaptive_law(obs: np.ndarray, z0: float, z1: float, prm: np.ndarray):
    """Adaptive depth compensation (model.md §6, in the style of Chen et al. 2006).

    z0 = theta_hat, an estimate of 1/d: nu = k1 e1 + theta_hat rho_d,
    theta_hat' = gamma e1 rho_d, omega = omega_d - k2 (e3 + e1 xd2 - e2 xd1).
    """
    e1, e2, e3 = obs[OBS_E1], obs[OBS_E2], obs[OBS_E3]
    rho = obs[OBS_RHOD]
    nu = prm[ADA_K1] * e1 + z0 * rho
    omega = obs[OBS_WD] - prm[ADA_K2] * (e3 + e1 * obs[OBS_XD2] - e2 * obs[OBS_XD1])
    return nu, omega, prm[ADA_GAMMA] * e1 * rho, 0.0


@njit(cache=True)
def pendant_law(obs: np.ndarray, z0: float, z1: float, prm: np.ndarray):
    """Teach pendant (§2.2): the operator's (nu, omega) = prm[0], prm[1], open loop."""
    return prm[0], prm[1], 0.0, 0.0


# The compiled loop calls the built-in laws through one integer-dispatched kernel: a law
# passed as a first-class function would break numba's on-disk cache (its index cannot
# be saved again once it holds overloads for several laws).
LAW_PAPER, LAW_KANAYAMA, LAW_ADAPTIVE, LAW_PENDANT = 0, 1, 2, 3


@njit(cache=True, inline="always")
def builtin_law(kind: int, obs: np.ndarray, z0: float, z1: float, prm: np.ndarray):
    if kind == LAW_KANAYAMA:
        return kanayama_law(obs, z0, z1, prm)
    if kind == LAW_ADAPTIVE:
        return adaptive_law(obs, z0, z1, prm)
    if kind == LAW_PENDANT:
        return pendant_law(obs, z0, z1, prm)
    return paper_law(obs, z0, z1, prm)


LAW_CODES = {paper_law: LAW_PAPER, kanayama_law: LAW_KANAYAMA, adaptive_law: LAW_ADAPTIVE,
             pendant_law: LAW_PENDANT}
