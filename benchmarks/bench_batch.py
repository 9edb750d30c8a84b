"""Benchmark: gain maps. A 64 x 64 k1 x k2 map of 60 s runs at 1 ms (the paper preset's
error system), visservo's parallel numba kernel against the same RK4 vectorised with
numpy over all runs (the obvious alternative), in the same run.
Run: python benchmarks/bench_batch.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from visservo import batch, config


def numpy_batch(P: np.ndarray, dt: float, n_steps: int, nud: float, wd: float) -> np.ndarray:
    """The same RK4 of (13)+(14)+(15) with sgn, vectorised over runs with numpy."""
    d, k1, k2, Vd = (P[:, i] for i in (batch.P_D, batch.P_K1, batch.P_K2, batch.P_VD))
    w = P[:, [batch.P_E1, batch.P_E2, batch.P_E3, batch.P_P0, batch.P_XD1, batch.P_XD2]].T.copy()

    def f(w):
        e1, e2, e3, p, xd1, xd2 = w
        om = wd + p
        nu = k1 * e1 + Vd * np.sign(e1)
        return np.array([-d * (nu - nud) + e2 * om + xd2 * p, -e1 * om - xd1 * p, p,
                         -k2 * p - e3 + e2 * xd1 - e1 * xd2, -d * nud + xd2 * wd, -xd1 * wd])

    for _ in range(n_steps):
        a = f(w)
        b = f(w + 0.5 * dt * a)
        c = f(w + 0.5 * dt * b)
        e = f(w + dt * c)
        w += dt / 6 * (a + 2 * b + 2 * c + e)
    return w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="a 16 x 16 map")
    a = ap.parse_args()
    n = 16 if a.quick else 64
    cfg = config.load("paper")
    cfgs = [cfg.replace(controller={"k1": k1, "k2": k2})
            for k2 in np.linspace(0.5, 20, n) for k1 in np.linspace(1, 100, n)]
    batch.run_batch(cfgs[:2], 0.01)  # compile / load the cache
    t0 = time.perf_counter()
    settle, finals = batch.run_batch(cfgs, 60.0)
    wall = time.perf_counter() - t0
    steps = len(cfgs) * 60000
    print(f"{n}x{n} map of 60 s runs at 1 ms on {os.cpu_count()} cores "
          f"({steps:.2e} robot-steps)")
    print(f"{'visservo numba kernel, prange over runs':44s} {wall:7.2f} s  "
          f"{steps / wall:.2e} robot-steps/s   targets: <= 15 s, >= 2e7 steps/s")
    P = np.array([batch.run_params(c)[0] for c in cfgs])
    short = 2000  # numpy is timed on 2 s of simulated time and scaled
    t0 = time.perf_counter()
    w = numpy_batch(P, 1e-3, short, cfg.reference.speed, cfg.reference.omega)
    wall_np = (time.perf_counter() - t0) * 60000 / short
    _, fin2 = batch.run_batch(cfgs, 2.0)
    agree = np.max(np.abs(w[:4].T - fin2))
    print(f"{'numpy vectorised over runs (scaled from 2 s)':44s} {wall_np:7.2f} s  "
          f"{steps / wall_np:.2e} robot-steps/s   (same runs agree to {agree:.1e} at 2 s)")


if __name__ == "__main__":
    main()
