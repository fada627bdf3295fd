"""Timing of Plant.advance: 1-s coast and burn steps, and a ~6000-s coast in 1-s steps.

Run: .venv/bin/python benchmarks/bench_plant.py   (from the repo root)
Prints microseconds per advance() call (best of several repeats) for each gravity model
and integrator, so the sim node's per-tick cost is known.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from deorbit_guidance.cases import CASES
from deorbit_guidance.constants import MU_WGS84_M3PS2
from sim_node import GRAVITY_MODELS, INTEGRATORS, Plant


def _best_per_call(make, call, n_calls, repeats):
    best = float("inf")
    for _ in range(repeats):
        plant = make()
        t0 = time.perf_counter()
        for _ in range(n_calls):
            call(plant)
        best = min(best, (time.perf_counter() - t0) / n_calls)
        # a plant at EI turns advance() into a no-op, which would fake a fast timing
        assert not plant.done and not plant.propellant_depleted, "benchmark left its regime"
    return best


def main():
    r0, v0 = CASES["circular-15"].state(MU_WGS84_M3PS2)
    d = -v0 / np.linalg.norm(v0)
    print(f"{'integrator':<10} {'gravity':<8} {'coast 1 s':>12} {'burn 1 s':>12} "
          f"{'6000 s coast as 1-s steps':>28}")
    for integ in INTEGRATORS:
        # 200 one-second calls per repeat: a 200-s retro burn stays well above EI
        n, reps = (200, 5) if integ == "solve_ivp" else (200, 30)
        for model in GRAVITY_MODELS:
            def make(model=model, integ=integ):
                return Plant(r0, v0, gravity_model=model, integrator=integ)
            coast = _best_per_call(make, lambda p: p.advance(1.0, False), n, reps)
            burn = _best_per_call(make, lambda p: p.advance(1.0, True, d), n, reps)
            plant = make()
            t0 = time.perf_counter()
            for _ in range(6000):
                plant.advance(1.0, False)
            whole = time.perf_counter() - t0
            print(f"{integ:<10} {model:<8} {coast * 1e6:>9.1f} us {burn * 1e6:>9.1f} us "
                  f"{whole * 1e3:>14.1f} ms ({whole / 6000 * 1e6:.1f} us/step)")
    for integ in INTEGRATORS:
        plant = Plant(r0, v0, gravity_model="j2j3j4", integrator=integ)
        t0 = time.perf_counter()
        plant.advance(6000.0, False)
        print(f"single advance(6000 s) coast, j2j3j4, {integ}: "
              f"{(time.perf_counter() - t0) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
