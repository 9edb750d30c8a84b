import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from visservo import config, kernels, loop, simulate
from visservo.controllers import PaperController


def _error_twin(cfg: config.Config) -> config.Config:
    """The error-mode config starting from the same e, xd and p as cfg's physical start."""
    y = simulate.initial_state(cfg, PaperController.from_config(cfg.controller),
                               simulate.reference_from_config(cfg.reference, cfg.camera))
    ye = simulate.physical_to_error_state(cfg, y)
    return cfg.replace(sim={"mode": "error"},
                       robot={"e1": ye[0], "e2": ye[1], "e3": ye[2]})


cameras = st.fixed_dictionaries({
    "d": st.floats(0.15, 1.0), "theta0": st.floats(-3.0, 3.0),
    "px": st.floats(-1, 1), "py": st.floats(-1, 1),
    "oc1": st.floats(-1, 1), "oc2": st.floats(-1, 1),
})


@settings(max_examples=6, deadline=None)
@given(cam=cameras, start=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-3, 3)))
def test_physical_equals_error_mode_smooth_switch(cam, start):
    """World -> camera -> transform gives the same e(t) as integrating (13)+(14)+(15)."""
    cfg = config.load("figure8", overrides=["sim.control_rate=0", "controller.switch=tanh",
                                            "controller.eps=0.05", "controller.v_max=0",
                                            "controller.omega_max=0"])
    cfg = cfg.replace(camera=cam, robot=dict(zip(("x", "y", "theta"), start, strict=True)))
    phys = simulate.simulate(cfg, duration=5.0)
    err = simulate.simulate(_error_twin(cfg), duration=5.0)
    assert phys.status == err.status == "ok"
    assert np.max(np.abs(phys.e - err.e)) < 1e-8
    assert np.max(np.abs(phys["p"] - err["p"])) < 1e-8


def test_physical_equals_error_mode_sgn_to_chattering_level():
    cfg = config.load("figure8", overrides=["sim.control_rate=0", "controller.switch=sgn",
                                            "camera.d=0.5", "camera.theta0=-1.0"])
    phys = simulate.simulate(cfg, duration=10.0)
    err = simulate.simulate(_error_twin(cfg), duration=10.0)
    diff = np.max(np.abs(phys.e - err.e))
    assert diff < 5e-3  # sgn chatters at O(dt); the two integrations chatter differently
    assert np.max(np.abs(phys.e[0] - err.e[0])) < 1e-12


def test_lyapunov_non_increasing_paper_preset(paper):
    """Assumption 1 holds (|nu_d| = 0.3 <= Vd = 1): V only falls, up to sgn chattering."""
    res = simulate.simulate(paper, duration=20.0)
    dV = np.diff(res["V"])
    assert res["V"][-1] < 0.2 * res["V"][0]
    assert np.max(dV) < 1e-5


def _event_driven_paper(cfg: config.Config, t_eval: np.ndarray) -> np.ndarray:
    """(13)+(14)+(15) with sgn, solved exactly between switching events; while sliding,
    e1 is held at 0 by the equivalent control nu_eq = nu_d + (e2 w + xd2 p)/d."""
    c, r = cfg.controller, cfg.reference
    d, k1, k2, Vd, nud, wd = cfg.camera.d, c.k1, c.k2, c.Vd, r.speed, r.omega

    def nu_eq(w):
        e1, e2, e3, p, xd1, xd2 = w
        return nud + (e2 * (wd + p) + xd2 * p) / d

    def f(_, w, sigma):
        e1, e2, e3, p, xd1, xd2 = w
        om = wd + p
        nu = nu_eq(w) if sigma == 0 else k1 * e1 + Vd * sigma
        de1 = 0.0 if sigma == 0 else -d * (nu - nud) + e2 * om + xd2 * p
        return [de1, -e1 * om - xd1 * p, p, -k2 * p - e3 + e2 * xd1 - e1 * xd2,
                -d * nud + xd2 * wd, -xd1 * wd]

    w = np.array([cfg.robot.e1, cfg.robot.e2, cfg.robot.e3, c.p0, r.xd1, r.xd2])
    sigma, t, t_end = (1 if w[0] > 0 else -1), 0.0, t_eval[-1]
    ts, ws = [], []
    while t < t_end - 1e-12:
        if sigma == 0:
            def ev(_, w, s):
                return abs(nu_eq(w)) - Vd
            ev.direction = 1
        else:
            def ev(_, w, s):
                return w[0]
            ev.direction = -sigma  # e1 heads back to 0 from the side sigma
        ev.terminal = True
        inside = t_eval[(t_eval >= t) & (t_eval <= t_end)]
        sol = solve_ivp(f, (t, t_end), w, args=(sigma,), events=ev, rtol=1e-11, atol=1e-12,
                        method="DOP853", dense_output=True)
        t_stop = sol.t[-1]
        sel = inside[inside <= t_stop]
        ts.extend(sel)
        if sel.size:
            ws.extend(sol.sol(sel).T)
        w, t = sol.y[:, -1].copy(), t_stop
        if sigma != 0:
            w[0] = 0.0
            q = nu_eq(w)
            sigma = 0 if abs(q) <= Vd else int(np.sign(q))
        else:
            sigma = int(np.sign(nu_eq(w)))
        t_eval = t_eval[t_eval > t_stop]
    return np.array(ws)


def test_paper_preset_against_event_driven_solver(paper):
    t_eval = np.linspace(0.0, 10.0, 51)
    exact = _event_driven_paper(paper, t_eval)
    res = simulate.simulate(paper, duration=10.0)
    idx = np.searchsorted(res.t, t_eval - 1e-9)
    rk4 = np.column_stack([res[n][idx] for n in ("e1", "e2", "e3", "p")])
    err = np.max(np.abs(rk4 - exact[:, :4]))
    assert err < 5e-3  # RK4 with sgn: about 0.8 dt (model.md §4)
    # it converges like dt: a 4x finer step is several times closer
    fine = simulate.simulate(paper.replace(sim={"dt": 2.5e-4, "record_dt": 0.01}), duration=10.0)
    idx = np.searchsorted(fine.t, t_eval - 1e-9)
    rk4f = np.column_stack([fine[n][idx] for n in ("e1", "e2", "e3", "p")])
    assert np.max(np.abs(rk4f - exact[:, :4])) < err / 2


@pytest.mark.parametrize("d, theta0", [(1 / 3, 0.3), (0.2, -0.6), (0.5, 1.2), (0.25, 2.5)])
def test_figure8_converges_in_the_world(d, theta0):
    """The controller is never told d; it converges for cameras it knows nothing of."""
    cfg = config.load("figure8", overrides=[f"camera.d={d}", f"camera.theta0={theta0}"])
    res = simulate.simulate(cfg, duration=60.0)
    last = res.t > 59.0
    dist = np.hypot(res["X"] - res["Xd"], res["Y"] - res["Yd"])[last]
    head = np.abs(np.angle(np.exp(1j * (res["theta"] - res["thetad"]))))[last]
    assert dist.max() < 0.05
    assert math.degrees(head.max()) < 3.0


def test_sample_and_hold_period_is_whole_steps(figure8):
    dt, n = simulate.timing(figure8)
    assert n == 17 and dt * n == pytest.approx(1 / 60)
    res = simulate.simulate(figure8, duration=1.0)
    v = res["v"]
    # the command only changes at control instants (every 1/60 s)
    changes = res.t[1:][np.abs(np.diff(v)) > 0]
    phase = (changes * 60) % 1.0
    assert np.all((phase < 0.02) | (phase > 0.98))


def test_python_law_runs_through_the_python_loop(figure8):
    """A law written in plain Python gives the same run as the compiled one."""
    class PyPaper(PaperController):
        law = staticmethod(kernels.paper_law.py_func)

    c = figure8.controller
    args = dict(k1=c.k1, k2=c.k2, Vd=c.Vd, switch=c.switch, eps=c.eps, p0=c.p0)
    fast = simulate.simulate(figure8, PaperController(**args), duration=0.5)
    slow = simulate.simulate(figure8, PyPaper(**args), duration=0.5)
    assert np.array_equal(fast.e, slow.e)


def test_divergence_is_reported_not_raised(figure8):
    cfg = figure8.replace(controller={"k1": 1e4, "v_max": 0.0, "switch": "sgn"},
                          sim={"control_rate": 5.0})
    res = simulate.simulate(cfg, duration=30.0)
    assert res.status == "diverged" and "non-finite" in res.message
    assert np.all(np.abs(res.e[:-1]) < loop.DIVERGENCE_LIMIT * 10)


def test_stepper_chunks_equal_one_run(figure8):
    whole = simulate.simulate(figure8, duration=2.0)
    st_ = simulate.Stepper(figure8)
    rows = [st_.advance(0.5)[0] for _ in range(4)]
    assert st_.t == pytest.approx(whole.t[-1], abs=1e-9)
    last = rows[-1][-1]
    assert np.allclose(last[loop.COLUMNS.index("e1"):loop.COLUMNS.index("e3") + 1],
                       whole.e[-1], atol=1e-12)


@pytest.mark.parametrize("vision", [False, True])
def test_pendant_drives_the_exact_unicycle_arc_even_out_of_view(figure8, vision):
    """Teach: the pendant's (v, omega) moves the robot along the closed-form arc of (4),
    and vision only records; the camera losing the robot does not stop it."""
    from visservo.controllers import PendantController
    from visservo.recording import _arc

    cfg = figure8.replace(sim={"control_rate": 30.0},
                          vision={"measurement": "vision" if vision else "truth"})
    st = simulate.Stepper(cfg, PendantController(0.3, 0.4))
    st.frame_sink = []
    st.advance(12.0)  # r = 0.75 m from (-1, 1): the robot leaves the view for a while
    X, Y, th = _arc(cfg.robot.x, cfg.robot.y, cfg.robot.theta, 0.3, 0.4, st.t)
    assert st.y[:3] == pytest.approx([X, Y, th], abs=1e-7)
    if vision:
        status = np.array([f[1] for f in st.frame_sink])
        assert len(status) == 360 and (status == loop.MEAS_LOST).any()
        assert (status == loop.MEAS_MEASURED).sum() > 30
