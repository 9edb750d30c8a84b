import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visservo import config, kernels, simulate
from visservo.controllers import PaperController, lyapunov_rate
from visservo.references import Reference

finite = st.floats(-2, 2)


def test_chained_kinematics_12_from_finite_differences():
    """Along a physical run, x(t) obeys (12): x1' = -d v + x2 w, x2' = -x1 w, x3' = w."""
    cfg = config.load("figure8", overrides=["sim.control_rate=0", "controller.switch=tanh",
                                            "controller.eps=0.05", "sim.record_dt=0.001",
                                            "camera.d=0.4", "camera.theta0=-0.8"])
    res = simulate.simulate(cfg, duration=4.0)
    t, h = res.t, res.t[1] - res.t[0]
    x1, x2, x3, v, w = (res[n] for n in ("x1", "x2", "x3", "v", "omega"))
    dx1 = (x1[2:] - x1[:-2]) / (2 * h)
    dx2 = (x2[2:] - x2[:-2]) / (2 * h)
    dx3 = (x3[2:] - x3[:-2]) / (2 * h)
    i = slice(1, -1)
    d = cfg.camera.d
    assert np.max(np.abs(dx1 - (-d * v[i] + x2[i] * w[i]))) < 1e-4
    assert np.max(np.abs(dx2 - (-x1[i] * w[i]))) < 1e-4
    assert np.max(np.abs(dx3 - w[i])) < 1e-4
    # the paper's printed (11), x = +R m, gives x1' = +d v + x2 w: clearly not what we have
    assert np.max(np.abs(dx1 - (d * v[i] + x2[i] * w[i]))) > 0.05
    assert t[-1] == pytest.approx(4.0)


@settings(max_examples=200, deadline=None)
@given(e=st.tuples(finite, finite, finite), p=finite, xd=st.tuples(finite, finite),
       wd=finite, nud=st.floats(-1, 1), d=st.floats(0.05, 2), sw=st.sampled_from(["sgn", "sat"]))
def test_lyapunov_rate_identity(e, p, xd, wd, nud, d, sw):
    """dV/dt along (14)+(15) equals the proof's reduced form (17), at random states."""
    ctl = PaperController(k1=3.0, k2=2.0, Vd=1.0, switch=sw, eps=0.1)
    obs = np.zeros(kernels.N_OBS)
    obs[kernels.OBS_E1:kernels.OBS_E3 + 1] = e
    obs[kernels.OBS_XD1], obs[kernels.OBS_XD2] = xd
    obs[kernels.OBS_WD] = wd
    nu, om, p_dot, _ = ctl.command(obs, (p, 0.0))
    de1, de2, de3, *_ = kernels.error_rhs(*e, *xd, nu, om, nud, wd, d)
    vdot = e[0] * de1 + e[1] * de2 + e[2] * de3 + p * p_dot
    s = kernels.switch(e[0], kernels.SGN if sw == "sgn" else kernels.SAT, 0.1)
    assert vdot == pytest.approx(lyapunov_rate(e[0], p, d, 3.0, 2.0, 1.0, nud, s), abs=1e-9)
    if sw == "sgn":  # (17): under Assumption 1 (|nu_d| <= Vd)
        assert vdot <= -d * 3.0 * e[0] ** 2 - 2.0 * p * p + 1e-12


def test_switch_functions():
    assert kernels.switch(0.2, kernels.SGN, 1.0) == 1.0
    assert kernels.switch(-1e-9, kernels.SGN, 1.0) == -1.0
    assert kernels.switch(0.0, kernels.SGN, 1.0) == 0.0
    assert kernels.switch(0.05, kernels.SAT, 0.1) == pytest.approx(0.5)
    assert kernels.switch(-5.0, kernels.SAT, 0.1) == -1.0
    assert kernels.switch(0.1, kernels.TANH, 0.1) == pytest.approx(math.tanh(1.0))


@pytest.mark.parametrize("kind, params", [
    (kernels.REF_CONSTANT, (0.3, -0.2, 0.5, 0.4, 0.7)),
    (kernels.REF_CONSTANT, (0.3, -0.2, 0.5, 0.4, 0.0)),
    (kernels.REF_CIRCLE, (0.1, 0.2, 0.8, 0.4, -1.57)),
    (kernels.REF_FIGURE8, (0.0, 0.1, 1.5, 0.75, 20.0)),
])
def test_references_are_unicycles(kind, params):
    """nu_d, omega_d in closed form match finite differences of the pose; theta continuous."""
    ref = Reference(kind, params)
    s = np.linspace(0, 40, 40001)
    rows = ref.sample_many(s)
    h = s[1] - s[0]
    X, Y, th, v, w = rows.T
    dX, dY, dth = (np.gradient(a, h) for a in (X, Y, th))
    inner = slice(2, -2)
    assert np.allclose(dX[inner], (v * np.cos(th))[inner], atol=1e-5)
    assert np.allclose(dY[inner], (v * np.sin(th))[inner], atol=1e-5)
    assert np.allclose(dth[inner], w[inner], atol=1e-4)
    assert np.max(np.abs(np.diff(th))) < 0.01


def test_figure8_speed_range_matches_model():
    ref = Reference(kernels.REF_FIGURE8, (0.0, 0.0, 1.5, 0.75, 20.0))
    rows = ref.sample_many(np.linspace(0, 20, 2001))
    assert rows[:, 3].min() == pytest.approx(0.314, abs=0.01)
    assert rows[:, 3].max() == pytest.approx(0.666, abs=0.01)
    assert np.max(np.abs(rows[:, 4])) <= 1.0


def test_numba_cache_folder_follows_the_compiled_sources(tmp_path):
    """An edit of kernels.py must not reuse a cached loop that inlined the old kernels."""
    import visservo

    for name in visservo.COMPILED_SOURCES:
        (tmp_path / name).write_text("x = 1\n")
    first = visservo.numba_cache_dir(tmp_path)
    assert first == visservo.numba_cache_dir(tmp_path)
    (tmp_path / "kernels.py").write_text("x = 2\n")
    assert visservo.numba_cache_dir(tmp_path) != first
    import numba

    assert numba.config.CACHE_DIR == str(visservo.numba_cache_dir())  # in force here
