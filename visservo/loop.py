"""The fixed-step RK4 loop shared by both simulation modes (numba-compiled).

One source, two uses: ``run_loop`` compiled for the built-in control laws (named by an
integer, ``kernels.LAW_CODES``), and the same source run as plain Python, with
``builtin_law`` replaced, for any control law ``law(obs, z0, z1, params) -> (nu, omega,
z0', z1')`` (see ``simulate.python_loop``).
"""

from __future__ import annotations

import math

import numpy as np

from visservo.kernels import (
    CAM_A1,
    CAM_A2,
    CAM_OC1,
    CAM_OC2,
    CAM_TH0,
    MODE_PHYSICAL,
    N_OBS,
    N_Y,
    OBS_E1,
    OBS_E2,
    OBS_E3,
    OBS_M1,
    OBS_M2,
    OBS_MD1,
    OBS_MD2,
    OBS_RHOD,
    OBS_T,
    OBS_THETA,
    OBS_THETAD,
    OBS_WD,
    OBS_XD1,
    OBS_XD2,
    OBS_XD3,
    Y_S,
    Y_Z0,
    Y_Z1,
    builtin_law,
    chained,
    depth_factor,
    error_rhs,
    jit,
    jit_inline,
    reference_sample,
    unchained,
    world_to_image,
)

# Columns of the recorded array, in order.
COLUMNS = (
    "t", "X", "Y", "theta", "Xd", "Yd", "thetad",
    "e1", "e2", "e3", "p", "z1", "v", "omega",
    "x1", "x2", "x3", "xd1", "xd2", "xd3",
    "m1", "m2", "md1", "md2", "nud", "omegad",
)
N_COL = len(COLUMNS)
# Truth array filled by observe(): what the simulation knows and the controller does not.
TR_X, TR_Y, TR_TH, TR_XD, TR_YD, TR_THD, TR_NUD, TR_X1, TR_X2, TR_X3 = range(10)
N_TRUTH = 10

STATUS_OK, STATUS_DIVERGED = 0, 1
# The measurement handed to run_loop for its control instants: meas[0] says which.
# truth: the model's image coordinates; measured: meas[1:4] = (m1, m2, theta) as the
# camera and the angle sensor gave them; lost: the robot is out of view, apply the
# command meas[4:6] and leave the law's state alone.
MEAS_TRUTH, MEAS_MEASURED, MEAS_LOST = 0, 1, 2
N_MEAS = 6
DIVERGENCE_LIMIT = 1e6


@jit_inline
def observe(mode, y, cam, theta0_known, ref_kind, ref, rate, t, obs, truth):
    """Fill obs (the controller's inputs) and truth from the state y at time t."""
    Xd, Yd, thd, vs, ws = reference_sample(ref_kind, ref, y[Y_S])
    nu_d, omega_d = rate * vs, rate * ws
    if mode == MODE_PHYSICAL:
        X, Y, th = y[0], y[1], y[2]
        m1, m2 = world_to_image(X, Y, cam)
        md1, md2 = world_to_image(Xd, Yd, cam)
        k = depth_factor(cam, t)
        if k != 1.0:  # a moving camera scales the image about Oc
            m1, m2 = cam[CAM_OC1] + k * (m1 - cam[CAM_OC1]), cam[CAM_OC2] + k * (m2 - cam[CAM_OC2])
            md1 = cam[CAM_OC1] + k * (md1 - cam[CAM_OC1])
            md2 = cam[CAM_OC2] + k * (md2 - cam[CAM_OC2])
        x1, x2, x3 = chained(m1, m2, th, theta0_known)
        xd1, xd2, xd3 = chained(md1, md2, thd, theta0_known)
    else:
        xd1, xd2, xd3 = y[3], y[4], y[5]
        x1, x2, x3 = y[0] + xd1, y[1] + xd2, y[2] + xd3
        m1, m2 = unchained(x1, x2, x3)
        md1, md2 = unchained(xd1, xd2, xd3)
        th, thd = x3 + cam[CAM_TH0], xd3 + cam[CAM_TH0]
        X = Y = Xd = Yd = math.nan
    # the reference's image-plane speed along its heading: nu_d (a1 cos^2 + a2 sin^2)
    if cam[CAM_A1] == cam[CAM_A2]:
        obs[OBS_RHOD] = nu_d * cam[CAM_A1] * depth_factor(cam, t)
    else:
        cd, sd = math.cos(thd - cam[CAM_TH0]), math.sin(thd - cam[CAM_TH0])
        obs[OBS_RHOD] = nu_d * (cam[CAM_A1] * cd * cd + cam[CAM_A2] * sd * sd) * depth_factor(cam, t)
    obs[OBS_T] = t
    obs[OBS_E1], obs[OBS_E2], obs[OBS_E3] = x1 - xd1, x2 - xd2, x3 - xd3
    obs[OBS_XD1], obs[OBS_XD2], obs[OBS_XD3] = xd1, xd2, xd3
    obs[OBS_WD] = omega_d
    obs[OBS_M1], obs[OBS_M2], obs[OBS_MD1], obs[OBS_MD2] = m1, m2, md1, md2
    obs[OBS_THETA], obs[OBS_THETAD] = th, thd
    truth[TR_X], truth[TR_Y], truth[TR_TH] = X, Y, th
    truth[TR_XD], truth[TR_YD], truth[TR_THD] = Xd, Yd, thd
    truth[TR_NUD] = nu_d
    truth[TR_X1], truth[TR_X2], truth[TR_X3] = x1, x2, x3


@jit_inline
def use_measurement(meas, theta0_known, obs):
    """Replace the robot's part of obs by a measurement (m1, m2, theta)."""
    x1, x2, x3 = chained(meas[1], meas[2], meas[3], theta0_known)
    obs[OBS_E1], obs[OBS_E2], obs[OBS_E3] = x1 - obs[OBS_XD1], x2 - obs[OBS_XD2], x3 - obs[OBS_XD3]
    obs[OBS_M1], obs[OBS_M2], obs[OBS_THETA] = meas[1], meas[2], meas[3]


@jit_inline
def clamp(u, u_max):
    """Actuator limit |u| <= u_max; u_max <= 0 means no limit."""
    if u_max <= 0.0:
        return u
    return min(u_max, max(-u_max, u))


@jit_inline
def command(law_kind, lprm, y, obs, v_max, w_max):
    """The law's output at the observation in obs, with the actuator limits."""
    nu, om, dz0, dz1 = builtin_law(law_kind, obs, y[Y_Z0], y[Y_Z1], lprm)
    return clamp(nu, v_max), clamp(om, w_max), dz0, dz1


@jit_inline
def rhs(mode, t, y, held, v_h, w_h, law_kind, lprm, v_max, w_max, cam, theta0_known, d,
        ref_kind, ref, rate, obs, truth, dy):
    """dy = f(t, y): the closed loop, with the command held (sample-and-hold) or live."""
    if held:
        nu, om, dz0, dz1 = v_h, w_h, 0.0, 0.0
        if mode != MODE_PHYSICAL:
            observe(mode, y, cam, theta0_known, ref_kind, ref, rate, t, obs, truth)
    else:
        observe(mode, y, cam, theta0_known, ref_kind, ref, rate, t, obs, truth)
        nu, om, dz0, dz1 = command(law_kind, lprm, y, obs, v_max, w_max)
    if mode == MODE_PHYSICAL:
        # unicycle (4)
        dy[0] = nu * math.cos(y[2])
        dy[1] = nu * math.sin(y[2])
        dy[2] = om
        for j in range(3, 6):
            dy[j] = 0.0
    else:
        r = error_rhs(y[0], y[1], y[2], y[3], y[4], nu, om, truth[TR_NUD], obs[OBS_WD],
                      d * depth_factor(cam, t))
        for j in range(6):
            dy[j] = r[j]
    dy[Y_Z0] = dz0
    dy[Y_Z1] = dz1
    dy[Y_S] = rate


@jit
def record(row, t, y, nu, om, obs, truth):
    row[0] = t
    row[1], row[2], row[3] = truth[TR_X], truth[TR_Y], truth[TR_TH]
    row[4], row[5], row[6] = truth[TR_XD], truth[TR_YD], truth[TR_THD]
    row[7], row[8], row[9] = obs[OBS_E1], obs[OBS_E2], obs[OBS_E3]
    row[10], row[11] = y[Y_Z0], y[Y_Z1]
    row[12], row[13] = nu, om
    row[14], row[15], row[16] = truth[TR_X1], truth[TR_X2], truth[TR_X3]
    row[17], row[18], row[19] = obs[OBS_XD1], obs[OBS_XD2], obs[OBS_XD3]
    row[20], row[21], row[22], row[23] = obs[OBS_M1], obs[OBS_M2], obs[OBS_MD1], obs[OBS_MD2]
    row[24], row[25] = truth[TR_NUD], obs[OBS_WD]


@jit
def finite_and_bounded(y):
    for j in range(y.shape[0]):
        if not (abs(y[j]) < DIVERGENCE_LIMIT):
            return False
    return True


@jit
def run_loop(mode, y, t0, dt, n_steps, hold_steps, rec_every, law_kind, lprm, v_max, w_max,
             cam, theta0_known, d, ref_kind, ref, rate, meas, out):
    """Advance y (in place) by n_steps RK4 steps of dt; record every rec_every steps.

    hold_steps = 0: the law is evaluated at every RK4 stage (continuous control).
    hold_steps = n: sample-and-hold, the law is evaluated every n steps and its
    command held; its own state z advances by forward Euler over the period.
    meas (see MEAS_*) replaces the model's view of the robot at the control instants.
    Rows go to out (at most out.shape[0]). Returns (rows written, steps done, status).
    """
    obs = np.zeros(N_OBS)
    truth = np.zeros(N_TRUTH)
    ks = np.zeros((4, N_Y))
    tmp = np.zeros(N_Y)
    held = hold_steps > 0
    v_h = w_h = 0.0
    n_rows = 0
    for i in range(n_steps + 1):
        t = t0 + i * dt
        sample = held and i % hold_steps == 0 and i < n_steps
        rec = i % rec_every == 0 and n_rows < out.shape[0]
        if sample or rec:
            observe(mode, y, cam, theta0_known, ref_kind, ref, rate, t, obs, truth)
        if sample:
            if meas[0] == MEAS_LOST:
                v_h, w_h, dz0, dz1 = meas[4], meas[5], 0.0, 0.0
            elif meas[0] == MEAS_MEASURED:
                use_measurement(meas, theta0_known, obs)
                v_h, w_h, dz0, dz1 = command(law_kind, lprm, y, obs, v_max, w_max)
                if rec:  # the record shows the truth
                    observe(mode, y, cam, theta0_known, ref_kind, ref, rate, t, obs, truth)
            else:
                v_h, w_h, dz0, dz1 = command(law_kind, lprm, y, obs, v_max, w_max)
        if rec:
            if held:
                nu, om = v_h, w_h
            else:
                nu, om, _, _ = command(law_kind, lprm, y, obs, v_max, w_max)
            record(out[n_rows], t, y, nu, om, obs, truth)
            n_rows += 1
        if sample:
            # the law's own state z advances by forward Euler over the control period
            y[Y_Z0] += hold_steps * dt * dz0
            y[Y_Z1] += hold_steps * dt * dz1
        if not finite_and_bounded(y):
            return n_rows, i, 1
        if i == n_steps:
            break
        # classical RK4: stages at t, t + dt/2, t + dt/2, t + dt
        for stage in range(4):
            a = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0)
            for j in range(N_Y):
                tmp[j] = y[j] + a * dt * ks[stage - 1, j] if stage else y[j]
            rhs(mode, t + a * dt, tmp, held, v_h, w_h, law_kind, lprm, v_max, w_max, cam,
                theta0_known, d, ref_kind, ref, rate, obs, truth, ks[stage])
        for j in range(N_Y):
            y[j] += dt / 6.0 * (ks[0, j] + 2.0 * ks[1, j] + 2.0 * ks[2, j] + ks[3, j])
    return n_rows, n_steps, 0
