"""Peer comparison with PyElastica: wall time to reach the same tip error on a dynamic cantilever.

    python -m benchmarks.peer            # both engines over a few resolutions, and the ratios
    python -m benchmarks.peer --quick    # a few resolutions (about 20 s)
    python -m benchmarks.peer --json     # the rows as JSON

PyElastica is a benchmark dependency only: ``pip install -e ".[peer]"`` (or
``pip install "pyelastica>=0.3"``); without it only this engine's rows are printed.

The case (:class:`Cantilever`): a straight steel rod, 1 m long, solid circular section of 5 mm
radius, E = 200 GPa, 7500 kg/m^3, Poisson ratio 0.3, clamped at x = 0, no gravity and no damping,
at rest, loaded at t = 0 by a constant transverse tip force P (the suddenly applied load) whose
static deflection is 1 mm (1e-3 of the length: the response is linear to about 1e-6). The
reference is the Euler-Bernoulli modal solution: with the clamped-free modes ``phi_n`` (roots
``beta_n L`` of ``1 + cos cosh = 0``) and ``omega_n = beta_n^2 sqrt(EI / rho A)``, the tip
deflection is ``sum_n P phi_n(L)^2 / (EI beta_n^4 L) (1 - cos(omega_n t))``, summed over
:data:`MODES` modes (their static sum matches ``P L^3 / 3 EI`` to 6e-7). The error of a run is
the largest deviation of its tip deflection from the reference over one fundamental period, at
every stored time, divided by the static deflection.

Both engines model the same rod: the same length, section, E, density, clamp (position and
direction held at x = 0) and tip force; each is resolved its own way. This engine's clamp fixes
the end node and a ghost node one edge behind it, with half a Voronoi cell of bending spring
between them and the first edge (second order).

* This engine: implicit midpoint (second order, symplectic), ``n`` nodes and a time step ``dt``
  chosen freely; planar (x, z) and 3-D networks. Rotary inertia of the section and shear are not
  modelled, as in Euler-Bernoulli theory.
* PyElastica: a shearable, extensible Cosserat rod with ``n - 1`` elements and the position
  Verlet scheme, explicit: its step is bounded by its fastest modes, the axial waves across one
  element (``dx / c``, ``c = sqrt(E / rho)``) and, the tighter up to 81 nodes, the
  shear-rotation of a section (about ``r / c_shear``, ``c_shear = sqrt(G / rho)``; measured: runs
  at 1.2 times that blow up). Each resolution runs at the largest step of 0.8, 0.5 or 0.3
  times the smaller limit (:data:`ELASTICA_SAFETY`) that stays bounded; only that run's wall
  time counts. It also
  carries the section's rotary inertia and shear, which Euler-Bernoulli theory drops: a
  difference of order ``(r / L)^2`` = 2.5e-5 in the frequencies. Its clamp fixes the first node
  and the first element's directors, so the first half element stays straight: its error falls
  as ``dx``, not ``dx^2``.

Wall times are single-threaded, after a warm-up run of each engine in the same process (numba
compilation excluded), on a shared machine: compare the ratios of one run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import brentq

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from physics import Loads, Model, RodNetwork, integrate  # noqa: E402
from physics.materials import SEED_STEEL, Material  # noqa: E402
from physics.sections import SolidCircle  # noqa: E402

MODES = 40
# PyElastica's step / its stability limit min(r / c_shear, dx / c), tried in turn until the run
# stays bounded (a tip error above BLOW_UP: the true response never exceeds twice the static one)
ELASTICA_SAFETY = (0.8, 0.5, 0.3)
BLOW_UP = 2.0
OUR_NODES = (11, 21, 41, 81, 161)
OUR_STEPS = (25, 50, 100, 200, 400, 800)  # per fundamental period
ELASTICA_NODES = (11, 21, 41, 81, 161, 321, 641)
TARGETS = (0.3, 0.1, 0.03, 0.015)  # tip error / static deflection
INSTALL_HINT = 'PyElastica is not installed: pip install -e ".[peer]" (or "pyelastica>=0.3")'


@dataclass(frozen=True)
class Cantilever:
    """The shared case (SI units): a clamped-free round rod under a sudden tip force."""

    length: float = 1.0
    radius: float = 0.005
    youngs_modulus: float = SEED_STEEL.youngs_modulus
    density: float = SEED_STEEL.density
    poisson_ratio: float = 0.3
    deflection: float = 1e-3  # static tip deflection (m)

    @property
    def section(self) -> SolidCircle:
        return SolidCircle(self.radius)

    @property
    def material(self) -> Material:
        return Material("peer-steel", self.youngs_modulus, self.density, self.poisson_ratio)

    @property
    def bending_stiffness(self) -> float:
        """EI (N m^2)."""
        return self.youngs_modulus * self.section.I1

    @property
    def tip_force(self) -> float:
        """P (N) whose static tip deflection is ``deflection``: P = 3 EI delta / L^3."""
        return 3.0 * self.bending_stiffness * self.deflection / self.length**3

    @cached_property
    def beta(self) -> np.ndarray:
        """beta_n (1/m) of the first :data:`MODES` clamped-free modes."""
        return np.array([_mode_root(n) for n in range(MODES)]) / self.length

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies (rad/s) of the modes."""
        mass_per_length = self.density * self.section.area
        return self.beta**2 * math.sqrt(self.bending_stiffness / mass_per_length)

    @property
    def period(self) -> float:
        """Fundamental period (s)."""
        return 2.0 * math.pi / float(self.omega[0])

    def tip_mode_values(self) -> np.ndarray:
        """phi_n(L), with ``phi_n`` normalised to ``int phi_n^2 dx = L``; written with decaying
        exponentials so that high modes do not cancel catastrophically."""
        z = self.beta * self.length
        one_minus_sigma = (np.sin(z) - np.cos(z) - np.exp(-z)) / (np.sinh(z) + np.sin(z))
        sigma = 1.0 - one_minus_sigma
        # cosh z - sigma sinh z = ((1 - sigma) e^z + (1 + sigma) e^-z) / 2
        hyperbolic = 0.5 * (one_minus_sigma * np.exp(z) + (1.0 + sigma) * np.exp(-z))
        return hyperbolic - np.cos(z) + sigma * np.sin(z)

    def tip_reference(self, t: np.ndarray) -> np.ndarray:
        """Euler-Bernoulli tip deflection (m, along the force) at times ``t`` (s)."""
        phi = self.tip_mode_values()
        weight = self.tip_force * phi**2 / (self.bending_stiffness * self.beta**4 * self.length)
        return (weight * (1.0 - np.cos(np.outer(t, self.omega)))).sum(axis=1)

    def static_tip_series(self) -> float:
        """The modal series of the static tip deflection (m), for checking it against P L^3/3EI."""
        phi = self.tip_mode_values()
        weight = self.tip_force * phi**2 / (self.bending_stiffness * self.beta**4 * self.length)
        return float(weight.sum())


def _mode_root(n: int) -> float:
    """The n-th root (from 0) of ``1 + cos z cosh z = 0``, as ``cos z + 1 / cosh z = 0``."""
    centre = (n + 0.5) * math.pi
    low, high = (1.0, 2.5) if n == 0 else (centre - 1.0, centre + 1.0)
    return brentq(lambda z: math.cos(z) + 1.0 / math.cosh(z), low, high, xtol=1e-14)


@dataclass
class Run:
    """One simulation: engine, nodes, time step (s), steps, tip deflection error / static
    deflection over one fundamental period, wall time (s)."""

    engine: str
    nodes: int
    dt: float
    steps: int
    error: float
    wall_s: float

    def row(self) -> dict:
        return {
            "engine": self.engine,
            "nodes": self.nodes,
            "dt_s": self.dt,
            "steps": self.steps,
            "error": self.error,
            "wall_s": round(self.wall_s, 4),
        }


def tip_error(case: Cantilever, t: np.ndarray, tip: np.ndarray) -> float:
    """Largest |tip - reference| / static deflection at the times ``t`` (s)."""
    if not np.all(np.isfinite(tip)):
        raise FloatingPointError("non-finite tip deflection")
    return float(np.max(np.abs(tip - case.tip_reference(t)))) / case.deflection


# ---------------------------------------------------------------------------------- this engine
def run_ours(case: Cantilever, nodes: int, steps: int, planar: bool = True) -> Run:
    """This engine over one period in ``steps`` implicit midpoint steps with ``nodes`` nodes."""
    started = time.perf_counter()  # one whole simulation, model build included, timed once
    net = RodNetwork(planar=planar)
    end = [case.length, 0.0] if planar else [case.length, 0.0, 0.0]
    rod = net.add_rod(
        section=case.section,
        material=case.material,
        start=[0.0] * len(end),
        end=end,
        n_nodes=nodes,
        m1_hint=None if planar else [0.0, 0.0, 1.0],
    )
    net.clamp(rod)
    model = Model(net, gravity=0.0)
    tip = rod.nodes[-1]
    force = np.zeros(len(end))
    force[-1] = -case.tip_force
    dt = case.period / steps
    out = integrate(
        model,
        model.rest_state(),
        case.period,
        dt,
        scheme="implicit_midpoint",
        loads=Loads(forces={tip: force}),
        record_energies=False,
    )
    wall = time.perf_counter() - started
    deflection = np.array([-model.positions(s)[tip][-1] for s in out.states])
    engine = "ours (planar)" if planar else "ours (3-D)"
    return Run(engine, nodes, dt, out.n_steps, tip_error(case, out.t, deflection), wall)


# ---------------------------------------------------------------------------------- PyElastica
def elastica_available() -> bool:
    """Whether PyElastica can be imported."""
    try:
        import elastica  # noqa: F401
    except ImportError:
        return False
    return True


def elastica_version() -> str:
    """The installed PyElastica's version."""
    from importlib.metadata import version

    return version("pyelastica")


def run_elastica(case: Cantilever, nodes: int, samples: int = 200, safety: float = 0.8) -> Run:
    """PyElastica over one period with ``nodes - 1`` elements, position Verlet at ``safety``
    times its stability limit; the tip sampled ``samples`` times."""
    import elastica as ea

    class Simulation(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.CallBacks):
        pass

    class SuddenTipForce(ea.NoForces):
        """A constant force on the last node from t = 0 on."""

        def __init__(self, force: np.ndarray) -> None:
            super().__init__()
            self.force = force

        def apply_forces(self, system, time: float = 0.0) -> None:
            system.external_forces[:, -1] += self.force

    class TipRecorder(ea.CallBackBaseClass):
        def __init__(self, step_skip: int, record: list) -> None:
            super().__init__()
            self.every, self.record = step_skip, record

        def make_callback(self, system, time: float, current_step: int) -> None:
            if current_step % self.every == 0:
                self.record.append((time, -float(system.position_collection[2, -1])))

    started = time.perf_counter()  # one whole simulation, model build included, timed once
    elements = nodes - 1
    shear_modulus = case.youngs_modulus / (2.0 * (1.0 + case.poisson_ratio))
    limit = min(
        case.length / elements / math.sqrt(case.youngs_modulus / case.density),
        case.radius / math.sqrt(shear_modulus / case.density),
    )
    steps = math.ceil(case.period / (safety * limit))
    steps = samples * math.ceil(steps / samples)  # the tip is sampled every steps / samples
    sim = Simulation()
    rod = ea.CosseratRod.straight_rod(
        elements,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        case.length,
        case.radius,
        case.density,
        youngs_modulus=case.youngs_modulus,
        shear_modulus=shear_modulus,
    )
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(SuddenTipForce, np.array([0.0, 0.0, -case.tip_force]))
    record: list[tuple[float, float]] = []
    sim.collect_diagnostics(rod).using(TipRecorder, step_skip=steps // samples, record=record)
    sim.finalize()
    with contextlib.redirect_stdout(io.StringIO()):  # it prints the final time
        ea.integrate(ea.PositionVerlet(), sim, case.period, steps, progress_bar=False)
    wall = time.perf_counter() - started
    t, tip = (np.array(column) for column in zip(*record, strict=True))
    return Run("pyelastica", nodes, case.period / steps, steps, tip_error(case, t, tip), wall)


def stable_elastica(case: Cantilever, nodes: int) -> Run:
    """PyElastica's run at the largest step of :data:`ELASTICA_SAFETY` that stays bounded."""
    for safety in ELASTICA_SAFETY:
        try:
            run = run_elastica(case, nodes, safety=safety)
        except FloatingPointError:
            continue
        if run.error < BLOW_UP:
            return run
    raise FloatingPointError(f"PyElastica blew up with {nodes} nodes at every step tried")


# ---------------------------------------------------------------------------------- report
def run_all(case: Cantilever, quick: bool = False) -> list[Run]:
    """Every run of both engines (PyElastica's only if installed), after a warm-up of each."""
    nodes = OUR_NODES[:2] if quick else OUR_NODES
    others = ELASTICA_NODES[2:4] if quick else ELASTICA_NODES  # quick: 0.16 and 0.08
    run_ours(case, 5, 4)
    run_ours(case, 5, 4, planar=False)
    runs = [
        run_ours(case, n, s, planar) for planar in (True, False) for n in nodes for s in OUR_STEPS
    ]
    if elastica_available():
        run_elastica(case, 5, samples=4)
        runs += [stable_elastica(case, n) for n in others]
    return runs


def front(runs: list[Run], engine: str) -> list[Run]:
    """The runs of ``engine`` that no other of its runs beats in both error and wall time."""
    mine = [r for r in runs if r.engine == engine]
    return [
        r
        for r in mine
        if not any(o.error < r.error and o.wall_s < r.wall_s for o in mine if o is not r)
    ]


def cheapest(runs: list[Run], engine: str, target: float) -> Run | None:
    """The fastest run of ``engine`` whose error is at most ``target``."""
    good = [r for r in runs if r.engine == engine and r.error <= target]
    return min(good, key=lambda r: r.wall_s, default=None)


def ratios(runs: list[Run]) -> list[dict]:
    """Per target error: the cheapest run of each engine and PyElastica's wall time over ours."""
    out = []
    for target in TARGETS:
        peer = cheapest(runs, "pyelastica", target)
        for engine in ("ours (planar)", "ours (3-D)"):
            mine = cheapest(runs, engine, target)
            ratio = peer.wall_s / mine.wall_s if peer and mine else None
            out.append(
                {
                    "target": target,
                    "engine": engine,
                    "ours_wall_s": mine.wall_s if mine else None,
                    "pyelastica_wall_s": peer.wall_s if peer else None,
                    "ratio": ratio,
                }
            )
    return out


def print_report(case: Cantilever, runs: list[Run]) -> None:
    print(
        f"cantilever: L = {case.length} m, r = {case.radius} m, E = {case.youngs_modulus:.3g} Pa, "
        f"rho = {case.density} kg/m^3, P = {case.tip_force:.4g} N, static tip deflection "
        f"{case.deflection} m, fundamental period {case.period:.5f} s"
    )
    print("every PyElastica run; this engine's runs on its error-wall time front (all: --json)")
    print(f"{'engine':<15}{'nodes':>6}{'dt (s)':>11}{'steps':>8}{'tip error':>11}{'wall (s)':>10}")
    for r in [r for r in runs if r.engine == "pyelastica" or r in front(runs, r.engine)]:
        print(
            f"{r.engine:<15}{r.nodes:>6}{r.dt:>11.3e}{r.steps:>8}{r.error:>11.2e}{r.wall_s:>10.3f}"
        )
    if not elastica_available():
        print(INSTALL_HINT)
        return
    print(f"\nPyElastica {elastica_version()}: wall time to reach a tip error, and the ratio")
    print(f"{'target':>8}  {'engine':<15}{'ours (s)':>10}{'PyElastica (s)':>16}{'ratio':>10}")
    for r in ratios(runs):
        cells = [
            "-" if r[k] is None else f"{r[k]:.3f}" for k in ("ours_wall_s", "pyelastica_wall_s")
        ]
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.3g}"
        print(f"{r['target']:>8.2g}  {r['engine']:<15}{cells[0]:>10}{cells[1]:>16}{ratio:>10}")


def main(argv: list[str] | None = None) -> list[Run]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few resolutions only")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args(argv)
    case = Cantilever()
    runs = run_all(case, args.quick)
    if args.json:
        print(json.dumps({"runs": [r.row() for r in runs], "ratios": ratios(runs)}, indent=2))
    else:
        print_report(case, runs)
    return runs


if __name__ == "__main__":
    main()
