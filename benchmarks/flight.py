"""The drag flight: accuracy and speed of the compiled integrator against ``solve_ivp``.

    python -m benchmarks.flight              # two tables
    python -m benchmarks.flight --json       # the same rows as JSON
    python -m benchmarks.flight --releases 10 --repeats 3   # a quicker run

``physics.flight.integrate_drag_flight`` (compiled Dormand-Prince 5(4), rtol 1e-10, atol 1e-12,
the landing on the step's dense output) is compared with the baseline it replaced: scipy's
``solve_ivp`` with the same pair (RK45), the same tolerances and a terminal ground event, with
and without the variational equations of ``physics.scenes.sensitivity``.

Accuracy. Seeded random releases in six regimes (``k`` the drag factor of ``a = -g z - k |v|
v``): vacuum-like, realistic birds, heavy drag, drag-limited (a bird at its terminal velocity
within millimetres, falling tens of seconds), steep descents and throws from the ground. For
each the landing point is computed by both and by a reference (scipy's DOP853 at rtol 3e-14,
atol 1e-15); the table gives the largest horizontal landing difference (m) and time difference
(s) in each regime. The reference integrates a rising release from its apex on: from the
ground, ``solve_ivp``'s event takes a low throw whose first step passes the apex for landed at
its release. Jacobian rows: the landing Jacobian of three random columns, relative to its
largest entry.

Speed. Microseconds per call of ``fly`` (with drag) and of the landing Jacobian with drag on
three columns, for a realistic 20 g stone (the Y catapult's ``realistic`` preset) and a
drag-limited bird. Both implementations are timed in the same process, alternating repeats
(AB BA ...); each figure is the fastest repeat of process CPU time (other load only adds time),
``ratio`` is baseline / compiled. ``fly`` includes its input checks; the baseline is the
integration and sampling alone.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
import timeit
from collections.abc import Callable
from datetime import date

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from physics.flight import (  # noqa: E402
    FLIGHT_ATOL,
    FLIGHT_RTOL,
    TIME_BOUND_MARGIN,
    Drag,
    drag_flight_time_bound,
    fly,
    integrate_drag_flight,
)
from physics.model import STANDARD_GRAVITY  # noqa: E402
from physics.scenes.ycatapult import PRESETS  # noqa: E402

G = STANDARD_GRAVITY
REFERENCE_RTOL, REFERENCE_ATOL = 3e-14, 1e-15
# Regimes: (log10 k range (1/m), height range (m), speed range (m/s), elevation range (deg)).
REGIMES = {
    "vacuum-like": ((-5.0, -3.0), (0.0, 2.0), (1.0, 40.0), (-60.0, 85.0)),
    "realistic": ((-3.0, -1.5), (0.0, 2.0), (1.0, 40.0), (-60.0, 85.0)),
    "heavy drag": ((-1.5, 0.5), (0.0, 3.0), (1.0, 40.0), (-60.0, 85.0)),
    "drag-limited": ((0.5, 3.5), (0.0, 3.0), (1.0, 40.0), (-60.0, 85.0)),
    "steep descents": ((-4.0, 2.0), (0.1, 5.0), (1.0, 60.0), (-89.9, -45.0)),
    "from the ground": ((-4.0, 2.0), (0.0, 0.0), (0.01, 40.0), (0.1, 89.0)),
}


def releases(regime: str, n: int, seed: int) -> list[tuple[float, np.ndarray]]:
    """``n`` seeded releases ``(k, [x, v])`` of a regime."""
    (k_lo, k_hi), (h_lo, h_hi), (s_lo, s_hi), (a_lo, a_hi) = REGIMES[regime]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = 10.0 ** rng.uniform(k_lo, k_hi)
        angle, heading = math.radians(rng.uniform(a_lo, a_hi)), rng.uniform(-0.5, 0.5)
        speed, c = rng.uniform(s_lo, s_hi), math.cos(angle)
        v = speed * np.array([c * math.cos(heading), c * math.sin(heading), math.sin(angle)])
        out.append((k, np.concatenate([[rng.normal(), rng.normal(), rng.uniform(h_lo, h_hi)], v])))
    return out


def _rhs(k: float, n_cols: int):
    """The flight and its variational equations for solve_ivp."""

    def rhs(_t, y):
        v = y[3:6]
        speed = float(np.linalg.norm(v))
        acc = -k * speed * v
        acc[2] -= G
        if not n_cols:
            return np.concatenate([v, acc])
        dp = y[6:].reshape(6, n_cols)
        a_mat = -k * (speed * np.eye(3) + np.outer(v, v) / speed)
        return np.concatenate([v, acc, dp[3:].ravel(), (a_mat @ dp[3:]).ravel()])

    return rhs


def solve_ivp_flight(y0: np.ndarray, k: float, method="RK45", rtol=FLIGHT_RTOL, atol=FLIGHT_ATOL):
    """The landing time and state by solve_ivp with a terminal ground event (the baseline)."""

    def hit_ground(_t, y):
        return y[2]

    hit_ground.terminal = True
    hit_ground.direction = -1
    t_max = TIME_BOUND_MARGIN * drag_flight_time_bound(y0[3:6], y0[2], G, k)
    sol = solve_ivp(
        _rhs(k, (y0.size - 6) // 6),
        (0.0, t_max),
        y0,
        method=method,
        events=hit_ground,
        rtol=rtol,
        atol=atol,
        dense_output=True,
    )
    if sol.status != 1:
        raise RuntimeError(f"solve_ivp flight did not land: {sol.message}")
    return float(sol.t_events[0][0]), sol.y_events[0][0]


def reference_flight(y0: np.ndarray, k: float) -> tuple[float, np.ndarray]:
    """The landing by DOP853 at tight tolerances, from the apex for a rising release (so that a
    release on the ground is not taken for its landing)."""
    if y0[5] <= 0.0:
        return solve_ivp_flight(y0, k, "DOP853", REFERENCE_RTOL, REFERENCE_ATOL)

    def apex(_t, y):
        return y[5]

    apex.terminal = True
    apex.direction = -1
    rise = solve_ivp(
        _rhs(k, (y0.size - 6) // 6),
        (0.0, y0[5] / G + 1.0),
        y0,
        method="DOP853",
        events=apex,
        rtol=REFERENCE_RTOL,
        atol=REFERENCE_ATOL,
    )
    t_apex, top = float(rise.t_events[0][0]), rise.y_events[0][0]
    t_fall, end = solve_ivp_flight(top, k, "DOP853", REFERENCE_RTOL, REFERENCE_ATOL)
    return t_apex + t_fall, end


def landing_jacobian(time_and_state: tuple[float, np.ndarray], n_cols: int) -> np.ndarray:
    """d(x, y) of the landing from a flight's final variational columns."""
    _, end = time_and_state
    dp = end[6:].reshape(6, n_cols)[:3]
    return dp[:2] + np.outer(end[3:5], -dp[2] / end[5])


def accuracy_rows(n: int) -> list[dict]:
    rows = []
    for seed, regime in enumerate(REGIMES):
        worst = {"compiled": 0.0, "solve_ivp": 0.0, "between": 0.0, "time": 0.0, "tof": 0.0}
        for k, y0 in releases(regime, n, seed):
            compiled = integrate_drag_flight(y0, k)
            t_base, base = solve_ivp_flight(y0, k)
            t_ref, ref = reference_flight(y0, k)
            for key, x in (("compiled", compiled.state), ("solve_ivp", base)):
                worst[key] = max(worst[key], float(np.abs(x[:2] - ref[:2]).max()))
            worst["between"] = max(
                worst["between"], float(np.abs(compiled.state[:2] - base[:2]).max())
            )
            worst["time"] = max(worst["time"], abs(compiled.time - t_ref))
            worst["tof"] = max(worst["tof"], t_ref)
        rows.append({"regime": regime, "releases": n, **worst})
    rng = np.random.default_rng(len(REGIMES))
    worst = {"compiled": 0.0, "solve_ivp": 0.0, "between": 0.0}
    for k, y0 in releases("realistic", n, 99) + releases("heavy drag", n, 98):
        y = np.concatenate([y0, rng.normal(size=18)])
        compiled = landing_jacobian((0.0, integrate_drag_flight(y, k).state), 3)
        base = landing_jacobian(solve_ivp_flight(y, k), 3)
        ref = landing_jacobian(reference_flight(y, k), 3)
        scale = float(np.abs(ref).max())
        worst["compiled"] = max(worst["compiled"], float(np.abs(compiled - ref).max()) / scale)
        worst["solve_ivp"] = max(worst["solve_ivp"], float(np.abs(base - ref).max()) / scale)
        worst["between"] = max(worst["between"], float(np.abs(compiled - base).max()) / scale)
    rows.append({"regime": "landing Jacobian (relative)", "releases": 2 * n, **worst})
    return rows


def _cpu_seconds(call: Callable[[], object], number: int) -> float:
    """CPU time (s) of one call, averaged over ``number`` calls."""
    timer = timeit.Timer(call, setup="gc.enable()", timer=time.process_time)  # gc on, as in use
    return timer.timeit(number) / number


def speed_rows(repeats: int) -> list[dict]:
    p = PRESETS["realistic"]
    stone = Drag(p.drag_coefficient, p.bird_diameter, p.air_density)
    feather = Drag(coefficient=0.47, diameter=0.025)  # at 1e-5 kg: terminal velocity 0.66 m/s
    release = np.array([-0.2, 0.05, 0.8, 15.0, 2.0, 12.0])
    columns = np.random.default_rng(0).normal(size=18)
    cases = {}
    for name, drag, mass in (
        ("realistic stone", stone, p.bird_mass),
        ("drag-limited", feather, 1e-5),
    ):
        k = drag.factor(mass)
        with_columns = np.concatenate([release, columns])
        cases[f"fly, {name}"] = (
            lambda d=drag, m=mass: fly(release[:3], release[3:], mass=m, drag=d),
            lambda k=k: _baseline_fly(release, k),
        )
        cases[f"landing Jacobian, {name}"] = (
            lambda k=k, y=with_columns: landing_jacobian(
                (0.0, integrate_drag_flight(y, k).state), 3
            ),
            lambda k=k, y=with_columns: landing_jacobian(solve_ivp_flight(y, k), 3),
        )
    rows = []
    for case, (compiled, baseline) in cases.items():
        compiled(), baseline()  # compile or load, untimed
        number = max(1, int(0.05 / max(_cpu_seconds(baseline, 1), 1e-6)))
        best = {"compiled": math.inf, "solve_ivp": math.inf}
        for r in range(repeats):
            order = ("compiled", "solve_ivp") if r % 2 == 0 else ("solve_ivp", "compiled")
            for key in order:
                call = compiled if key == "compiled" else baseline
                best[key] = min(
                    best[key], _cpu_seconds(call, number if key == "solve_ivp" else 20 * number)
                )
        rows.append(
            {
                "case": case,
                "compiled_us": 1e6 * best["compiled"],
                "solve_ivp_us": 1e6 * best["solve_ivp"],
                "ratio": best["solve_ivp"] / best["compiled"],
            }
        )
    return rows


def _baseline_fly(release: np.ndarray, k: float):
    """``fly``'s drag flight as it was: solve_ivp, then 60 samples on its dense output."""

    def hit_ground(_t, y):
        return y[2]

    hit_ground.terminal = True
    hit_ground.direction = -1
    t_max = TIME_BOUND_MARGIN * drag_flight_time_bound(release[3:], release[2], G, k)
    sol = solve_ivp(
        _rhs(k, 0),
        (0.0, t_max),
        release,
        events=hit_ground,
        rtol=FLIGHT_RTOL,
        atol=FLIGHT_ATOL,
        dense_output=True,
    )
    tf = float(sol.t_events[0][0])
    return sol.sol(np.linspace(0.0, tf, 60))[:3].T


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            model = next(line.split(":", 1)[1].strip() for line in info if "model name" in line)
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}, {date.today()}"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--releases", type=int, default=40, help="releases per regime")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats per case")
    args = parser.parse_args(argv)
    out = {"machine": machine(), "accuracy": accuracy_rows(args.releases)}
    out["speed"] = speed_rows(args.repeats)
    if args.json:
        print(json.dumps(out, indent=2))
        return out
    print(f"drag flight, {out['machine']}")
    print(
        f"\n{'largest landing difference':<30}{'releases':>9}{'compiled-ref':>14}"
        f"{'solve_ivp-ref':>15}{'compiled-solve_ivp':>20}{'time (s)':>10}{'longest (s)':>13}"
    )
    for r in out["accuracy"]:
        extra = f"{r['time']:>10.1e}{r['tof']:>13.3g}" if "time" in r else ""
        print(
            f"{r['regime']:<30}{r['releases']:>9}{r['compiled']:>14.1e}{r['solve_ivp']:>15.1e}"
            f"{r['between']:>20.1e}{extra}"
        )
    print(f"\n{'CPU time per call':<36}{'compiled (us)':>15}{'solve_ivp (us)':>16}{'ratio':>8}")
    for r in out["speed"]:
        print(
            f"{r['case']:<36}{r['compiled_us']:>15.1f}{r['solve_ivp_us']:>16.1f}{r['ratio']:>8.0f}"
        )
    return out


if __name__ == "__main__":
    main()
