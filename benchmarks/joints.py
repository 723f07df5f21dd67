"""Joint accuracy: rod networks against linear frame theory, and the convergence order.

    python -m benchmarks.joints              # markdown tables
    python -m benchmarks.joints --json       # the same rows as JSON

Two equal solid steel rods (r = 5 mm) of 1 m joined at a joint node, one clamped at its far end,
a small tip force on the other (``tests/builders.py:two_leg``), against the unit-load method's
closed form (``tests/frame_references.py``, bending + torsion + stretching); the three-rod Y
(0.5 m stem, 0.3 m arms) against the direct stiffness method; the L-frame's first out-of-plane
natural frequency against its continuum solution. ``error`` is the relative error of the tip
displacement vector (or of the frequency), ``order`` the observed order between consecutive
meshes (nodes per leg doubling their edges).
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

from builders import JOINT_ROD, two_leg, y_network  # noqa: E402
from frame_references import (  # noqa: E402
    Section,
    frame_displacements,
    l_frame_out_of_plane_frequencies,
    two_leg_tip_flexibility,
    y_frame,
)

from physics import Loads, solve_static  # noqa: E402
from physics.materials import STEEL  # noqa: E402

REF = Section.solid_circle(
    JOINT_ROD.radius, STEEL.youngs_modulus, STEEL.poisson_ratio, STEEL.density
)
FORCE = 1e-4  # N
MESHES = (6, 11, 21, 41, 81)


def tip_error(model, node, force, reference) -> float:
    res = solve_static(model, loads=Loads(forces={node: force}))
    u = model.positions(res.state)[node] - model.positions(model.rest_state())[node]
    return float(np.linalg.norm(u - reference) / np.linalg.norm(reference))


def two_leg_loads(turn_deg: float) -> dict[str, np.ndarray]:
    phi = math.radians(turn_deg)
    return {
        "out of plane": np.array([0.0, 0.0, FORCE]),
        "in plane, along the clamped leg": np.array([FORCE, 0.0, 0.0]),
        "in plane, normal to the tip leg": FORCE * np.array([-math.sin(phi), math.cos(phi), 0]),
    }


def two_leg_rows(turns=(30, 60, 90, 120), meshes=(11, 21)) -> list[dict]:
    rows = []
    for turn in turns:
        flexibility = two_leg_tip_flexibility(1.0, 1.0, math.radians(turn), REF, REF)
        for load, force in two_leg_loads(turn).items():
            errors = [tip_error(*two_leg(n, turn), force, flexibility @ force) for n in meshes]
            rows.append(_row(f"two legs, turn {turn} deg", load, meshes, errors))
    return rows


def y_rows(forks=(40, 80, 120), meshes=(11, 21)) -> list[dict]:
    rows = []
    for fork in forks:
        frame = y_frame(0.5, 0.3, math.radians(fork), REF, REF)
        for load, force in (
            ("out of plane", np.array([0.0, FORCE, 0.0])),
            ("in plane", np.array([FORCE, 0.0, 0.0])),
        ):
            reference = frame_displacements(frame, forces={2: force})[2, :3]
            errors = []
            for n in meshes:
                model, tips = y_network(n, fork)
                errors.append(tip_error(model, tips[0], force, reference))
            rows.append(_row(f"Y, fork {fork} deg", f"{load}, one arm tip", meshes, errors))
    return rows


def frequency_rows(meshes=(11, 21, 41)) -> list[dict]:
    reference = l_frame_out_of_plane_frequencies(1.0, 1.0, REF, REF, n_modes=1)[0]
    errors = [abs(out_of_plane_frequency(two_leg(n, 90)[0]) / reference - 1.0) for n in meshes]
    return [_row("L-frame, 90 deg", "first out-of-plane frequency", meshes, errors)]


def out_of_plane_frequency(model) -> float:
    """Lowest eigenfrequency (rad/s) of (K, M) at rest whose mode moves mostly along z."""
    rest = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(rest.q, rest, jacobian=jac)
    free = ~model.fixed
    omega2, modes = scipy.linalg.eigh(jac.to_dense()[np.ix_(free, free)], np.diag(model.mass[free]))
    z = np.zeros(model.n_dofs, dtype=bool)
    z[model.node_dofs[:, 2]] = True
    share = model.mass[free][z[free]] @ modes[z[free]] ** 2
    return math.sqrt(omega2[int(np.flatnonzero(share > 0.5)[0])])


def _row(case: str, load: str, meshes, errors) -> dict:
    row = {"case": case, "load": load}
    for n, e in zip(meshes, errors, strict=True):
        row[f"error_n{n}"] = e
    for (n0, e0), (n1, e1) in zip(
        zip(meshes, errors, strict=True), zip(meshes[1:], errors[1:], strict=True), strict=False
    ):
        row[f"order_{n0}_{n1}"] = math.log(e0 / e1) / math.log((n1 - 1) / (n0 - 1))
    return row


def markdown(rows: list[dict]) -> str:
    keys = [k for k in rows[0] if k not in ("case", "load")]
    head = ["case", "load"] + [
        k.replace("error_n", "error, n = ").replace("order_", "order ").replace("_", "-")
        for k in keys
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["case"], r["load"]]
        cells += [f"{r[k]:.3%}" if k.startswith("error") else f"{r[k]:.2f}" for k in keys]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, list[dict]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args(argv)
    turn = 90
    flexibility = two_leg_tip_flexibility(1.0, 1.0, math.radians(turn), REF, REF)
    convergence = []
    for load, force in list(two_leg_loads(turn).items())[:2]:
        errors = [tip_error(*two_leg(n, turn), force, flexibility @ force) for n in MESHES]
        convergence.append(_row("L-frame, 90 deg", load, MESHES, errors))
    tables = {
        "convergence": convergence,
        "two_legs": two_leg_rows(),
        "y": y_rows(),
        "frequency": frequency_rows(),
    }
    if args.json:
        print(json.dumps(tables, indent=2))
    else:
        for name, rows in tables.items():
            print(f"\n{name}\n")
            print(markdown(rows))
    return tables


if __name__ == "__main__":
    main()
