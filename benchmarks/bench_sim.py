"""Benchmark: 600 s of figure8 at 1 ms, visservo's RK4 loop against scipy's solve_ivp.

Both integrate the same closed loop with the same right-hand side (visservo.loop.rhs,
compiled): solve_ivp calls it from Python at each of its stages. Accuracy is the final
world position error against a reference run (visservo at dt = 0.125 ms). With sgn,
solve_ivp stalls at the onset of sliding; it is stopped at a wall-time cap and the
simulated time it reached is printed. Run: python benchmarks/bench_sim.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from visservo import config, loop, simulate

DURATION = 600.0


def visservo_run(cfg: config.Config, duration: float) -> tuple[float, np.ndarray]:
    simulate.simulate(cfg, duration=0.1)  # compile / load the numba cache: start-up excluded
    t0 = time.perf_counter()
    st = simulate.Stepper(cfg)
    st.advance(duration)
    return time.perf_counter() - t0, st.y[:3].copy()


class WallCap(Exception):
    pass


def scipy_run(cfg: config.Config, duration: float, method: str, rtol: float, cap: float):
    """solve_ivp on the continuous loop; returns (wall s, final pose, t reached, nfev)."""
    st = simulate.Stepper(cfg)
    c = cfg
    obs, truth, dy = np.zeros(14), np.zeros(10), np.zeros(9)
    args = (st._law_kind, st.controller.params, c.controller.v_max, c.controller.omega_max,
            st._cam, c.camera.theta0, c.camera.d, st.reference.kind, st._ref, c.reference.rate,
            obs, truth)
    mode = simulate.MODES[c.sim.mode]
    reached = [0.0]
    t_start = time.perf_counter()

    def f(t, y):
        if time.perf_counter() - t_start > cap:
            raise WallCap
        reached[0] = max(reached[0], t)
        loop.rhs(mode, t, y, False, 0.0, 0.0, *args, dy)
        return dy.copy()

    f(0.0, st.y.copy())  # warm the compiled rhs
    t_start = time.perf_counter()
    try:
        sol = solve_ivp(f, (0.0, duration), st.y.copy(), method=method, rtol=rtol,
                        atol=rtol * 1e-2)
        return time.perf_counter() - t_start, sol.y[:3, -1], duration, sol.nfev
    except WallCap:
        return time.perf_counter() - t_start, None, reached[0], None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="60 s instead of 600 s")
    ap.add_argument("--cap", type=float, default=30.0, help="wall-time cap for solve_ivp, s")
    a = ap.parse_args()
    duration = 60.0 if a.quick else DURATION
    base = config.load("figure8")
    cont = base.replace(sim={"control_rate": 0.0})
    print(f"figure8, {duration:g} s simulated, dt = 1 ms (wall times exclude start-up)\n")

    t_hold, _ = visservo_run(base, duration)
    print(f"{'visservo RK4, 60 Hz sample-and-hold (the preset)':58s} {t_hold:8.3f} s "
          f"{duration / t_hold:8.0f}x real time   target >= 1000x")

    ref_cfg = cont.replace(sim={"dt": 1.25e-4, "record_dt": 0.01})
    _, y_ref = visservo_run(ref_cfg, duration)
    t_rk4, y_rk4 = visservo_run(cont, duration)
    err_rk4 = np.hypot(*(y_rk4[:2] - y_ref[:2]))
    print(f"{'visservo RK4, continuous, sat':58s} {t_rk4:8.3f} s {duration / t_rk4:8.0f}x "
          f"real time   final error {err_rk4:.1e} m")
    for method, rtol in (("RK45", 1e-6), ("RK45", 1e-9), ("LSODA", 1e-9), ("DOP853", 1e-10)):
        wall, y, reached, nfev = scipy_run(cont, duration, method, rtol, a.cap)
        if y is None:
            print(f"{f'scipy solve_ivp {method} rtol={rtol:g}, sat':58s} {wall:8.3f} s  "
                  f"stopped at the cap, reached t = {reached:.1f} s")
            continue
        err = np.hypot(*(y[:2] - y_ref[:2]))
        print(f"{f'scipy solve_ivp {method} rtol={rtol:g}, sat':58s} {wall:8.3f} s "
              f"{duration / wall:8.0f}x real time   final error {err:.1e} m, "
              f"{t_rk4 and wall / t_rk4:.0f}x slower than visservo, {nfev} rhs calls")

    sgn = cont.replace(controller={"switch": "sgn"})
    t_sgn, _ = visservo_run(sgn, duration)
    print(f"\n{'visservo RK4, continuous, sgn':58s} {t_sgn:8.3f} s {duration / t_sgn:8.0f}x real time")
    for method in ("RK45", "LSODA"):
        wall, y, reached, _ = scipy_run(sgn, duration, method, 1e-6, a.cap)
        status = "finished" if y is not None else f"stalled: reached t = {reached:.2f} s at the cap"
        print(f"{f'scipy solve_ivp {method} rtol=1e-6, sgn':58s} {wall:8.3f} s  {status}")


if __name__ == "__main__":
    main()
