"""Newton convergence: iterations, residuals and energy drift at the default options.

    python -m benchmarks.convergence            # markdown tables
    python -m benchmarks.convergence --json     # the same rows as JSON

* ``elastica``: a 1 m cantilever (51 nodes, no gravity) under a dead tip load P with
  ``P L^2 / EI`` = 1, 2, 5, 10, solved from the straight rod in one increment
  (``solve_static``'s default) and, for the strip, in four; a thin strip (10 mm x 1 mm,
  E = 1 GPa: 1.2e7 times stiffer in stretch than in bending) and a solid steel circle
  (r = 5 mm), planar and 3-D. ``residual / P`` is the residual recomputed at the returned
  state; ``round-off / P`` the residual one rounding of every coordinate can leave
  (``eps max|x| sqrt(sum (EA / l)^2)``, the floor below which no state can go);
  ``tip error`` the tip drop against the inextensible elastica (``solve_bvp``).
* ``energy``: the first mode of the seed's 101-node steel strip at 1 mm tip amplitude (from
  the rest shape with the mode's velocity), 20 periods at dt = T / 100, with the default Newton
  options and tight ones (rtol 1e-12, xtol 1e-14): the largest relative change of the energy.

It uses only the engine's public interface, so it runs on earlier revisions too
(``PYTHONPATH=<checkout> python -m benchmarks.convergence``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from builders import cantilever  # noqa: E402
from references import elastica_tip_load  # noqa: E402

from physics import (  # noqa: E402
    Loads,
    Model,
    NewtonOptions,
    Rectangle,
    RodNetwork,
    SolidCircle,
    integrate,
    solve_static,
)
from physics.materials import STEEL, Material  # noqa: E402

SOFT = Material("thin strip", youngs_modulus=1e9, density=1000.0, poisson_ratio=0.3)
SECTIONS = {
    "strip": (Rectangle(width=0.01, thickness=0.001), SOFT),
    "circle": (SolidCircle(0.005), STEEL),
}
TIGHT = NewtonOptions(rtol=1e-12, xtol=1e-14, max_iter=60)


def elastica_row(name: str, planar: bool, load_factor: float, increments: int = 1) -> dict:
    section, material = SECTIONS[name]
    net = RodNetwork(planar=planar)
    ends = ([0.0, 0.0], [1.0, 0.0]) if planar else ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    rod = net.add_rod(
        section=section,
        material=material,
        start=ends[0],
        end=ends[1],
        n_nodes=51,
        m1_hint=None if planar else [0.0, 0.0, 1.0],
    )
    net.clamp(rod)
    model = Model(net, gravity=0.0)
    tip = rod.nodes[-1]
    load = load_factor * material.youngs_modulus * section.I1
    force = np.zeros(model.dim)
    force[-1] = -load
    loads = Loads(forces={tip: force})
    res = solve_static(model, loads=loads, increments=increments)
    ev = model.assemble(res.state.q, res.state, dead_load=model.dead_load_vector(loads))
    x = np.abs(res.state.q[model.node_dofs]).max()
    k = model.axial_stiffness / model.rest_length
    drop = -model.positions(res.state)[tip][2]
    return {
        "case": f"{name}, {'planar' if planar else '3-D'}",
        "PL^2/EI": load_factor,
        "increments": increments,
        "newton_iterations": res.newton_iterations,
        "residual_over_P": float(np.linalg.norm(ev.residual)) / load,
        "round_off_over_P": float(np.finfo(float).eps * x * math.sqrt(k @ k)) / load,
        "tip_error": drop / elastica_tip_load(load_factor).tip_drop - 1.0,
    }


def energy_row(scheme: str, options: NewtonOptions | None, label: str) -> dict:
    model, rod = cantilever(101)
    rest = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(rest.q, rest, jacobian=jac)
    free = ~model.fixed
    values, vectors = scipy.linalg.eigh(
        jac.to_dense()[np.ix_(free, free)], np.diag(model.mass[free]), subset_by_index=[0, 0]
    )
    omega = math.sqrt(values[0])
    mode = np.zeros(model.n_dofs)
    mode[free] = vectors[:, 0]
    mode *= 1e-3 / mode[model.node_dofs[rod.nodes[-1]][-1]]
    start = rest.copy()
    start.v = omega * mode
    period = 2.0 * math.pi / omega
    kwargs = {} if options is None else {"options": options}
    out = integrate(model, start, 20 * period, period / 100, scheme=scheme, **kwargs)
    e = out.energies
    total = e["stretch"] + e["bend"] + e["kinetic"]
    return {
        "scheme": scheme,
        "options": label,
        "energy_drift": float(np.max(np.abs(total / total[0] - 1.0))),
        "newton_per_step": out.n_newton / out.n_steps,
    }


def markdown(rows: list[dict]) -> str:
    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"{v:.2e}" if isinstance(v, float) and k != "PL^2/EI" else str(v)
                 for k, v in r.items()]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, list[dict]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args(argv)
    elastica = [elastica_row("strip", True, 1.0, increments=4)]
    for name in SECTIONS:
        for planar in (True, False):
            elastica += [elastica_row(name, planar, f) for f in (1.0, 2.0, 5.0, 10.0)]
    energy = [
        energy_row(scheme, options, label)
        for scheme in ("implicit_midpoint", "newmark")
        for options, label in ((None, "default"), (TIGHT, "tight"))
    ]
    tables = {"elastica": elastica, "energy": energy}
    if args.json:
        print(json.dumps(tables, indent=2))
    else:
        for name, rows in tables.items():
            print(f"\n{name}\n\n{markdown(rows)}")
    return tables


if __name__ == "__main__":
    main()
