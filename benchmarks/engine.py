"""Engine speed: milliseconds per implicit time step on reference cantilevers.

    python -m benchmarks.engine            # table
    python -m benchmarks.engine --json     # the same rows as JSON

Cases:

* ``cantilever3d_n51``: Py-DiSMech's rod-cantilever case (51 nodes, L = 0.1 m, 2 cm x 1 mm
  rectangle, E = 2 MPa, 1200 kg/m^3, nu = 0.5, gravity, dt = 0.01 s, 100 implicit Euler steps).
* ``beam2d_n50``: the seed paper's planar steel beam (50 nodes, 3 cm x 3.5 mm, E = 200 GPa,
  7500 kg/m^3, L = 1 m) sagging under gravity from straight, dt = 0.01 s, 100 implicit Euler steps.

``first_call_s`` is the wall time of the first launch in this process: it includes loading the
compiled kernels from numba's on-disk cache (or compiling them, the very first time). Timings are
single-threaded; the machine is shared, so each case reports the fastest of several repeats (as
``timeit`` advises: other load only ever adds time) and, as ``ms_per_step_median``, their median.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import timeit

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from physics import Model, Rectangle, RodNetwork, integrate  # noqa: E402
from physics.materials import SEED_STEEL, Material  # noqa: E402


def cantilever3d_n51() -> Model:
    soft = Material("dismech-rod", 2.0e6, 1200.0, 0.5)
    net = RodNetwork(planar=False)
    rod = net.add_rod(
        section=Rectangle(0.02, 0.001),
        material=soft,
        start=[0, 0, 0],
        end=[0.1, 0, 0],
        n_nodes=51,
        m1_hint=[0, 0, 1],
    )
    net.clamp(rod)
    return Model(net)


def beam2d_n50() -> Model:
    net = RodNetwork(planar=True)
    rod = net.add_rod(
        section=Rectangle(0.03, 0.0035), material=SEED_STEEL, start=[0, 0], end=[1.0, 0], n_nodes=50
    )
    net.clamp(rod)
    return Model(net)


CASES = {"cantilever3d_n51": cantilever3d_n51, "beam2d_n50": beam2d_n50}


def run_case(name: str, steps: int = 100, dt: float = 0.01, repeats: int = 10) -> dict:
    """Time ``steps`` implicit Euler steps of a case; returns one table row."""
    started = time.perf_counter()  # one call, the first: it includes the compilation
    model = CASES[name]()
    integrate(model, model.rest_state(), dt, dt, record_energies=False)
    first_call = time.perf_counter() - started
    out = integrate(model, model.rest_state(), steps * dt, dt, record_energies=False)
    walls = timeit.repeat(
        lambda: integrate(model, model.rest_state(), steps * dt, dt, record_energies=False),
        setup="gc.enable()",  # the collector runs, as it does outside a benchmark
        repeat=repeats,
        number=1,
    )
    per_step = [wall / out.n_steps for wall in walls]
    iters = out.n_newton / out.n_steps
    return {
        "case": name,
        "dofs": model.n_dofs,
        "ms_per_step": round(1e3 * min(per_step), 4),
        "ms_per_step_median": round(1e3 * statistics.median(per_step), 4),
        "newton_iters_per_step": round(iters, 3),
        "first_call_s": round(first_call, 3),
    }


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args(argv)
    rows = [run_case(name, repeats=args.repeats) for name in CASES]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(
            f"{'case':<18}{'dofs':>6}{'ms/step':>10}{'(median)':>10}{'newton/step':>13}"
            f"{'first call (s)':>16}"
        )
        for r in rows:
            print(
                f"{r['case']:<18}{r['dofs']:>6}{r['ms_per_step']:>10.3f}"
                f"{r['ms_per_step_median']:>10.3f}{r['newton_iters_per_step']:>13.2f}"
                f"{r['first_call_s']:>16.2f}"
            )
    return rows


if __name__ == "__main__":
    main()
