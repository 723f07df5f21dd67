"""The ``catapult`` command.

    catapult demo [--plot FILE] [--pull M] [--nodes N] [--scheme NAME] [--dt S]
    catapult launch --scene beam --pull M --angle DEG [--set KEY=VALUE ...] [--json] [--plot FILE]
    catapult study beam [--out DIR] [--quick]

``demo`` runs the engine on a built-in default: the seed paper's steel beam (1 m, 3 cm x 3.5 mm)
clamped upright, its tip pulled back by a static solve with displacement stepping, then released;
it prints a summary and writes a plot of the beam's shapes, the tip's path and the energies.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from physics import Model, Rectangle, RodNetwork, integrate, solve_static
from physics.materials import SEED_STEEL
from physics.validation import check_int_at_least, check_positive, check_range


def build_upright_beam(n_nodes: int) -> tuple[Model, int]:
    """The seed's planar steel beam, 1 m long, clamped at the origin and pointing up."""
    net = RodNetwork(planar=True)
    rod = net.add_rod(
        section=Rectangle(0.03, 0.0035),
        material=SEED_STEEL,
        start=[0.0, 0.0],
        end=[0.0, 1.0],
        n_nodes=n_nodes,
    )
    net.clamp(rod)
    return Model(net), rod.nodes[-1]


def run_demo(args: argparse.Namespace) -> int:
    pull = check_range("pull", args.pull, 0.0, 0.5, lo_inclusive=False)
    n_nodes = check_int_at_least("nodes", args.nodes, 3)
    dt = check_positive("dt", args.dt)
    started = time.perf_counter()
    model, tip = build_upright_beam(n_nodes)
    rest = model.rest_state()
    x_tip = rest.q[model.node_dofs[tip]]
    # pulled sideways; dropped by the shortening of an inextensible cantilever, 3 d^2 / (5 L)
    target = x_tip + np.array([-pull, -0.6 * pull**2])
    held = solve_static(model, prescribed={tip: target}, increments=10)
    model.release(tip)
    out = integrate(model, held.state, 0.25, dt, scheme=args.scheme, store_every=20)
    wall = time.perf_counter() - started
    tip_path = np.array([model.positions(s)[tip] for s in out.states])
    e = out.energies
    total = e["stretch"] + e["bend"] + e["kinetic"] + e["gravity"]
    print(f"stored elastic energy at the hold: {model.elastic_energy(held.state):.4f} J")
    speed = max(np.linalg.norm(model.velocities(s)[tip]) for s in out.states)
    print(f"max tip speed after release: {speed:.3f} m/s")
    print(f"energy drift over the release ({args.scheme}): {abs(total[-1] / total[0] - 1):.2e}")
    print(
        f"{out.n_steps} steps, {out.n_newton / out.n_steps:.2f} Newton iterations per step, "
        f"{wall:.2f} s wall time"
    )
    if args.plot:
        _plot(model, out, tip_path, args.plot)
        print(f"plot written to {args.plot}")
    return 0


def _plot(model, out, tip_path, filename: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(11, 4.5))
    picks = np.linspace(0, len(out.states) - 1, 7).astype(int)
    for k in picks:
        x = model.positions(out.states[k])
        ax.plot(x[:, 0], x[:, 2], lw=2, label=f"t = {out.t[k]:.3f} s")
    ax.plot(tip_path[:, 0], tip_path[:, 2], "k:", lw=1, label="tip path")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("Released steel beam (seed section, 1 m)")
    ax.legend(fontsize=7, loc="lower right")
    for kind in ("bend", "kinetic", "stretch"):
        ax_e.plot(out.t, out.energies[kind], label=kind)
    ax_e.set_xlabel("time (s)")
    ax_e.set_ylabel("energy (J)")
    ax_e.set_title("Energy exchange after release")
    ax_e.legend()
    fig.tight_layout()
    fig.savefig(filename, dpi=120)
    plt.close(fig)


def parse_settings(pairs: list[str]) -> dict:
    """``KEY=VALUE`` strings to a dict; values become int, float or bool where they parse."""
    out = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {pair!r}")
        out[key.strip()] = _parse_value(raw.strip())
    return out


def _parse_value(raw: str):
    if raw.lower() in ("true", "false"):
        return raw.lower() == "true"
    for kind in (int, float):
        try:
            return kind(raw)
        except ValueError:
            pass
    return raw


def run_launch(args: argparse.Namespace) -> int:
    from physics.scenes.beam import PRESETS, BeamCatapult

    if args.scene != "beam":
        raise ValueError(f"scene must be one of ['beam'], got {args.scene!r}")
    if args.preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {args.preset!r}")
    params = PRESETS[args.preset].with_values(**parse_settings(args.set))
    angle = np.radians(check_range("angle", args.angle, 0.0, 80.0))
    launch = BeamCatapult(params).simulate(args.pull, angle)
    result = launch.result
    if args.json:
        print(result.to_json(indent=2))
    else:
        _print_launch(result)
    if args.plot:
        _plot_beam_launch(launch, args.plot)
        if not args.json:
            print(f"plot written to {args.plot}")
    return 0 if result.status == "ok" else 1


def _print_launch(r) -> None:
    print(f"status: {r.status} {r.message}".rstrip())
    if r.status != "ok":
        return
    v = np.linalg.norm(r.release_velocity)
    print(f"range {r.range:.3f} m, flight {r.time_of_flight:.3f} s")
    print(
        f"separation after {1e3 * r.release_time:.1f} ms at {v:.3f} m/s, launch angle "
        f"{r.launch_angle:.1f} deg (last edge at {r.release_angle:.1f} deg)"
    )
    print(
        f"stored {r.stored_energy:.4f} J, bird {r.bird_kinetic_energy:.4f} J, "
        f"efficiency {100 * r.efficiency:.2f} %"
    )
    for w in r.warnings:
        print(f"warning: {w}")


def _plot_beam_launch(launch, filename: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model, r = launch.model, launch.result
    fig, ax = plt.subplots(figsize=(8, 4.5))
    x = model.positions(launch.hold)
    ax.plot(x[:, 0], x[:, 2], lw=2.5, color="tab:blue", label="beam at the hold")
    if launch.release is not None:
        x = model.positions(launch.release)
        ax.plot(x[:, 0], x[:, 2], lw=2.5, color="tab:orange", label="beam at separation")
    if r.trajectory:
        path = np.array(r.trajectory)
        ax.plot(path[:, 0], path[:, 2], "k--", lw=1, label="flight")
        ax.plot(*path[-1, [0, 2]], "rv", ms=9, label=f"landing, range {r.range:.2f} m")
    ax.axhline(0.0, color="0.5", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("Beam catapult launch")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(filename, dpi=120)
    plt.close(fig)


def run_study(args: argparse.Namespace) -> int:
    if args.name != "beam":
        raise ValueError(f"study must be one of ['beam'], got {args.name!r}")
    from catapult_cli.beam_study import run_beam_study

    summary = run_beam_study(args.out, quick=args.quick)
    for key, value in summary.items():
        print(f"{key}: {value}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="catapult", description="Elastic catapult simulator")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="release a pulled steel beam and plot it")
    demo.add_argument("--plot", default="demo.png", help="output PNG (default demo.png)")
    demo.add_argument("--pull", type=float, default=0.3, help="tip pull-back (m), in (0, 0.5]")
    demo.add_argument("--nodes", type=int, default=50, help="nodes on the beam (>= 3)")
    demo.add_argument(
        "--scheme",
        default="implicit_midpoint",
        choices=["implicit_euler", "implicit_midpoint", "newmark"],
    )
    demo.add_argument("--dt", type=float, default=1e-4, help="time step (s)")
    demo.set_defaults(run=run_demo)
    launch = sub.add_parser("launch", help="simulate one launch")
    launch.add_argument("--scene", default="beam", help="scene name (beam)")
    launch.add_argument("--preset", default="default", help="parameter preset (default, seed)")
    launch.add_argument("--pull", type=float, required=True, help="pull distance (m)")
    launch.add_argument("--angle", type=float, required=True, help="clamp angle (deg)")
    launch.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene parameter (repeatable)",
    )
    launch.add_argument("--json", action="store_true", help="print the result as JSON")
    launch.add_argument("--plot", help="write a PNG of the launch")
    launch.set_defaults(run=run_launch)
    study = sub.add_parser("study", help="regenerate a parametric study (CSV + PNG)")
    study.add_argument("name", help="study name (beam)")
    study.add_argument("--out", default="docs/figures", help="output folder")
    study.add_argument("--quick", action="store_true", help="coarse grids (seconds)")
    study.set_defaults(run=run_study)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except ValueError as exc:
        parser.exit(2, f"catapult: error: {exc}\n")


if __name__ == "__main__":
    sys.exit(main())
