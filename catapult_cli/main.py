"""The ``catapult`` command (``catapult --version``; ``catapult COMMAND --help`` shows every
option with its default).

    catapult demo [--plot FILE] [--pull M] [--nodes N] [--scheme NAME] [--dt S]
    catapult launch --scene beam --pull M --angle DEG [--set KEY=VALUE ...] [--target X]
                    [--json] [--plot FILE] [--html FILE.html]
    catapult launch --scene y [--preset NAME] --pull M --angle DEG [--yaw DEG] [--set KEY=VALUE ...]
                    [--target X[,Y]] [--json] [--plot FILE] [--animate FILE.gif] [--html FILE.html]
    catapult study beam [--out DIR] [--quick] [--no-progress]
    catapult study paper [--out DIR] [--quick] [--preset paper|realistic] [--no-progress]
    catapult sweep --scene y|beam [--preset NAME] --param NAME=VALUES [--param ...]
                   [--set KEY=VALUE] [--pull M] [--angle DEG] [--yaw DEG] [--spec FILE.json]
                   --out FILE.csv [--workers N | --scheduler ADDR] [--no-progress]
    catapult sweep --resume FILE.csv [--workers N | --scheduler ADDR]
    catapult train --algo ppo|sac|td3|tqc|ppo_lstm --out DIR [--timesteps N] [--seed S]
                   [--resume | -i MODEL.zip] [--env-id ID] [--env-kwargs KEY=VALUE ...]
                   [--conf-file FILE.yml] [--hyperparams KEY=VALUE ...] [--max-minutes M]
    catapult train-seeds --algos ALGO [ALGO ...] --seeds 0-4 --timesteps N --out DIR
                         [--env-kwargs KEY=VALUE ...] [--hyperparams KEY=VALUE ...]
                         [--workers N | --scheduler ADDR]
    catapult evaluate --out DIR [--task oneshot|multishot] [--methods NAME[,NAME ...]]
                      [--targets N] [--seed S] [--env-id ID] [--env-kwargs KEY=VALUE ...]
                      [--no-progress]

``demo`` runs the engine on a built-in default: the seed paper's steel beam (1 m, 3 cm x 3.5 mm)
clamped upright, its tip pulled back by a static solve with displacement stepping, then released;
it prints a summary and writes a plot of the beam's shapes, the tip's path and the energies.

``launch --scene y`` runs the Y catapult (``physics.scenes.ycatapult``): ``--angle`` is the pull
angle above the horizontal and ``--yaw`` turns the pull towards +y (degrees); ``--set`` values are
SI (angles in rad); the preset ``default`` is the scene's default (``paper``). ``--html`` writes
an interactive 3-D animation of the launch (``catapult_cli.html``). Output files are checked (and
their folders made) before anything is launched.

``sweep`` launches once per point of the product of the ``--param`` lists (``a,b,c`` or
``start:stop:num[:log]``) and appends a row per launch to ``--out`` (``studies.sweep``);
``--resume FILE`` continues an interrupted sweep from ``FILE.spec.json``. ``train`` runs rl-zoo3
(``agents.training``); ``--resume`` continues a killed run from its last checkpoint, and Ctrl-C
saves one first. Bad values are one-line errors (exit 2); a
file another run is writing stops the command with that run's process id (exit 1).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agents.records import FileInUseError
from physics import Model, Rectangle, RodNetwork, integrate, solve_static
from physics.extras import MissingExtraError, requires_extra
from physics.materials import SEED_STEEL
from physics.validation import check_int_at_least, check_positive, check_range
from studies.settings import parse_settings, parse_yaml_pairs

if TYPE_CHECKING:
    from studies.sweep import SweepSpec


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


def output_file(option: str, path: str | None) -> Path | None:
    """An output file named by ``option``, checked before anything is computed: its folder is
    made if missing; a path that is a folder, or a folder that cannot be made or written, is a
    ValueError naming the option."""
    if not path:
        return None
    file = Path(path)
    if file.is_dir():
        raise ValueError(f"{option} {path} is a folder: give a file name")
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{option} {path}: cannot make its folder ({exc.strerror})") from None
    if not os.access(file.parent, os.W_OK):
        raise ValueError(f"{option} {path}: its folder {file.parent} is not writable")
    return file


def output_folder(option: str, path: str) -> Path:
    """An output folder named by ``option``, made (with its parents) before anything is
    computed; ValueError naming the option if it cannot be."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{option} {path}: cannot make the folder ({exc.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{option} {path} is not writable")
    return folder


def run_demo(args: argparse.Namespace) -> int:
    plot = output_file("--plot", args.plot)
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
    model = held.model.released(tip)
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
    if plot:
        _plot(model, out, tip_path, plot)
        print(f"plot written to {plot}")
    return 0


def _plot(model, out, tip_path, filename: str) -> None:
    from catapult_plot import draw_rods, pyplot

    plt = pyplot()
    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(12.5, 4.5))
    picks = np.linspace(0, len(out.states) - 1, 7).astype(int)
    for k in picks:
        draw_rods(ax, model, out.states[k], label=f"t = {out.t[k]:.3f} s", lw=2)
    ax.plot(tip_path[:, 0], tip_path[:, 2], "k:", lw=1, label="tip path")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("Released steel beam (seed section, 1 m)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    e = out.energies
    gravity = e["gravity"] - e["gravity"][0]
    for values, label in (
        (e["bend"], "bending"),
        (e["stretch"], "stretching"),
        (e["kinetic"], "kinetic"),
        (gravity, "gravity, change since release"),
    ):
        ax_e.plot(out.t, values, label=label)
    total = e["bend"] + e["stretch"] + e["kinetic"] + gravity
    ax_e.plot(out.t, total, "k", lw=2, label="total: their sum")
    ax_e.set_xlabel("time (s)")
    ax_e.set_ylabel("energy (J)")
    ax_e.set_title("Energy exchange after release")
    ax_e.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(filename, dpi=120)
    plt.close(fig)


def run_launch(args: argparse.Namespace) -> int:
    """One launch of either scene: the summary (or JSON), then the files asked for."""
    outputs = {
        "plot": output_file("--plot", args.plot),
        "animate": output_file("--animate", args.animate),
        "html": output_file("--html", args.html),
    }
    target = parse_target(args.target, lateral=args.scene == "y")
    if args.scene == "y":
        launch, parts, bird, writers = _y_launch(args)
    else:
        if args.yaw is not None or args.animate:
            raise ValueError("--yaw and --animate apply to --scene y only")
        launch, parts, bird, writers = _beam_launch(args)
    result = launch.result
    if args.json:
        print(result.to_json(indent=2))
    else:
        (_print_y_launch if args.scene == "y" else _print_launch)(result)
        if target is not None and result.status == "ok":
            miss = math.hypot(result.range - target[0], result.lateral - target[1])
            print(f"target ({target[0]:g}, {target[1]:g}) m: missed by {miss:.3f} m")
    writers["html"] = partial(_write_html, parts=parts, bird=bird, target=target)
    for name, path in outputs.items():
        if path is not None:
            writers[name](launch, path)
            if not args.json:
                print(f"{name} written to {path}")
    return 0 if result.status == "ok" else 1


def parse_target(text: str | None, lateral: bool) -> np.ndarray | None:
    """``--target X`` or ``X,Y`` (m) as (x, y); the beam is planar, so its targets have y = 0."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--target expects X or X,Y in m, got {text!r}") from None
    if len(values) not in (1, 2) or not all(math.isfinite(v) for v in values):
        raise ValueError(f"--target expects X or X,Y in m (finite), got {text!r}")
    if len(values) == 2 and values[1] != 0.0 and not lateral:
        raise ValueError("--target: the beam is planar, its targets lie on the x axis (X only)")
    return np.array([values[0], values[1] if len(values) == 2 else 0.0])


def _beam_launch(args: argparse.Namespace):
    from catapult_cli.html import Part
    from physics.scenes.beam import MAX_CLAMP_ANGLE_DEG, PRESETS, BeamCatapult, BeamParams

    if args.preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {args.preset!r}")
    params = PRESETS[args.preset].with_values(**parse_settings(args.set, BeamParams))
    angle = np.radians(check_range("angle", args.angle, 0.0, MAX_CLAMP_ANGLE_DEG))
    launch = BeamCatapult(params).simulate(args.pull, angle)
    beam = tuple(launch.model.network.rods[0].nodes)
    return launch, [Part("beam", (beam,))], beam[-1], {"plot": _plot_beam_launch}


def _y_launch(args: argparse.Namespace):
    from catapult_cli.html import Part
    from physics.scenes.ycatapult import (
        DEFAULT_PRESET,
        MAX_ANGLE_DEG,
        MAX_YAW_DEG,
        PRESETS,
        YCatapult,
        YParams,
    )

    name = DEFAULT_PRESET if args.preset == "default" else args.preset
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {args.preset!r}")
    params = PRESETS[name].with_values(**parse_settings(args.set, YParams))
    angle = np.radians(check_range("angle", args.angle, 0.0, MAX_ANGLE_DEG))
    yaw = 0.0 if args.yaw is None else args.yaw
    yaw = np.radians(check_range("yaw", yaw, -MAX_YAW_DEG, MAX_YAW_DEG))
    launch = YCatapult(params).simulate(args.pull, angle, yaw)
    rig = launch.rig
    parts = [
        Part("frame", tuple(tuple(rod.nodes) for rod in rig.frame)),
        Part("band", (tuple(rig.string.nodes),)),
    ]
    return launch, parts, rig.pouch, {"plot": _plot_y_launch, "animate": _animate_y_launch}


def _write_html(launch, path: Path, *, parts, bird: int, target) -> None:
    from catapult_cli.html import write_launch_html

    r = launch.result
    landed = f"range {r.range:.3f} m, lateral {r.lateral:.3f} m" if r.status == "ok" else r.status
    title = f"{'Y' if launch.result.scene == 'y' else 'Beam'} catapult launch: {landed}"
    write_launch_html(launch, parts, bird, path, target, title)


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
    from catapult_plot import draw_rods, pyplot

    plt = pyplot()
    model, r = launch.model, launch.result
    fig, ax = plt.subplots(figsize=(8, 4.5))
    draw_rods(ax, model, launch.hold, label="beam at the hold", lw=2.5, color="tab:blue")
    if launch.release is not None:
        style = {"lw": 2.5, "color": "tab:orange"}
        draw_rods(ax, model, launch.release, label="beam at separation", **style)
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


def _print_y_launch(r) -> None:
    print(f"status: {r.status} {r.message}".rstrip())
    if r.status != "ok":
        return
    v = np.linalg.norm(r.release_velocity)
    print(f"range {r.range:.3f} m, lateral {r.lateral:.3f} m, flight {r.time_of_flight:.3f} s")
    print(
        f"separation after {1e3 * r.release_time:.1f} ms at {v:.3f} m/s, launch angle "
        f"{r.launch_angle:.1f} deg, heading {r.release_angle:.1f} deg"
    )
    e = r.energy
    print(
        f"stored {r.stored_energy:.4f} J (frame {e['frame_stored']:.4f} J, string "
        f"{e['string_stored']:.4f} J), bird {r.bird_kinetic_energy:.4f} J, "
        f"efficiency {100 * r.efficiency:.2f} % (the seed assumes 100 %)"
    )
    for w in r.warnings:
        print(f"warning: {w}")


def _y_figure(rows: int):
    """pyplot and a figure of ``rows`` x 2 axes."""
    from catapult_plot import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(rows, 2, figsize=(11, 4.2 * rows), squeeze=False)
    return plt, fig, axes


# The Y's states in the launch plot: colour, line style and the frame's line width (the band's
# is half of it), the rest shape widest so that the others drawn over it leave it visible.
Y_STATES = (("at rest", "0.6", "-", 4.5), ("held", "tab:blue", "-", 2.5))
Y_SEPARATION = ("at separation", "tab:orange", "--", 2.0)


def _plot_y_launch(launch, filename: str) -> None:
    """The Y (frame and band) at rest, held and at separation in side, top and front views
    (top row), and the flight from the side and from above (bottom row)."""
    from matplotlib.lines import Line2D

    from catapult_plot import VIEWS, draw_rods, pyplot, view_axes

    plt = pyplot()
    model = launch.model
    r, rig = launch.result, launch.rig
    states = [(launch.model.rest_state(), *Y_STATES[0]), (launch.hold, *Y_STATES[1])]
    if launch.release is not None:
        states.append((launch.release, *Y_SEPARATION))
    structure = np.vstack([launch.model.positions(state[0]) for state in states])
    path = np.array(r.trajectory) if r.trajectory else np.zeros((0, 3))
    fig = plt.figure(figsize=(13, 8.6))
    grid = fig.add_gridspec(2, 6, height_ratios=[1.35, 1.0])
    near = [fig.add_subplot(grid[0, 2 * k : 2 * k + 2]) for k in range(3)]
    far = [fig.add_subplot(grid[1, 3 * k : 3 * k + 3]) for k in range(2)]
    for ax, view in zip(near, ("side", "top", "front"), strict=True):
        for state, _, colour, style, width in states:
            draw_rods(ax, model, state, view, rig.frame, color=colour, ls=style, lw=width)
            band = (rig.string,)
            draw_rods(ax, model, state, view, band, color=colour, ls=style, lw=width / 2)
        title = "the Y, front view (from downrange)" if view == "front" else f"the Y, {view} view"
        view_axes(ax, title, view, structure, 0.03)
    for ax, view in zip(far, ("side", "top"), strict=True):
        for state, _, colour, style, width in states:
            draw_rods(ax, model, state, view, color=colour, ls=style, lw=width / 2)
        if len(path):
            h, v = VIEWS[view]
            ax.plot(path[:, h], path[:, v], "k--", lw=1)
            ax.plot(path[-1, h], path[-1, v], "rv", ms=8)
        view_axes(ax, f"flight, {view} view", view, np.vstack([structure, path]), 0.5)
    handles = [Line2D([], [], color=c, ls=s, lw=w, label=name) for name, c, s, w in Y_STATES]
    if launch.release is not None:
        name, c, s, w = Y_SEPARATION
        handles.append(Line2D([], [], color=c, ls=s, lw=w, label=name))
    handles += [
        Line2D([], [], color="k", lw=3, label="frame (thick)"),
        Line2D([], [], color="k", lw=1.2, label="band (thin)"),
        Line2D([], [], color="k", ls="--", lw=1, label="flight"),
        Line2D([], [], color="r", marker="v", ls="", ms=8, label="landing"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9)
    summary = f"range {r.range:.3f} m, lateral {r.lateral:.3f} m" if r.status == "ok" else r.status
    fig.suptitle(f"Y catapult launch: {summary}")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(filename, dpi=120)
    plt.close(fig)


def _animate_y_launch(launch, filename: str, fps: int = 15) -> None:
    """A GIF: the structure from the pull to separation (left, side view) and the bird's flight
    (right)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from catapult_plot import draw_rods, move_rods, view_axes

    r, model = launch.result, launch.model
    plt, fig, axes = _y_figure(1)
    near, far = axes[0]
    states = launch.release_path[:: max(1, math.ceil(len(launch.release_path) / 20))]
    states.append(launch.release if launch.release is not None else launch.hold)
    path = np.array(r.trajectory) if r.trajectory else np.zeros((0, 3))
    path = path[np.unique(np.linspace(0, len(path) - 1, min(len(path), 20)).astype(int))]
    structure = np.vstack([launch.model.positions(s) for s in states])
    view_axes(near, "Structure, side view", "side", structure, 0.05)
    view_axes(far, "Flight, side view", "side", np.vstack([structure, path]), 0.5)
    if len(path):
        far.plot(path[:, 0], path[:, 2], "k:", lw=0.8, label="flight path")
        far.legend(fontsize=8, loc="upper right")
    rods = draw_rods(near, model, states[0], "side", color="tab:blue", lw=2)
    rods_far = draw_rods(far, model, states[0], "side", color="tab:blue", lw=1)
    birds = [ax.plot([], [], "ro", ms=5)[0] for ax in (near, far)]
    pouch, t0 = launch.rig.pouch, launch.hold.time

    def frame(k: int) -> list:
        if k < len(states):
            move_rods(rods + rods_far, model, states[k], 2 * model.network.rods)
            bird = model.positions(states[k])[pouch]
            near.set_title(f"Structure, side view, t = {1e3 * (states[k].time - t0):.0f} ms")
        else:
            bird = path[k - len(states)]
        for marker in birds:
            marker.set_data([bird[0]], [bird[2]])
        return rods + rods_far + birds

    animation = FuncAnimation(fig, frame, frames=len(states) + len(path))
    animation.save(filename, writer=PillowWriter(fps=fps), dpi=80)
    plt.close(fig)


def run_study(args: argparse.Namespace) -> int:
    """A parametric study into ``--out``: a progress bar, then a short summary and the files."""
    out = output_folder("--out", args.out)
    progress = not args.no_progress
    if args.name == "paper":
        from studies.paper_study import run_paper_study, summary_lines

        preset = args.preset or "paper"
        summary = run_paper_study(out, quick=args.quick, preset=preset, progress=progress)
    else:
        if args.preset is not None:
            raise ValueError("--preset applies to the paper study only")
        from studies.beam_study import run_beam_study, summary_lines

        summary = run_beam_study(out, quick=args.quick, progress=progress)
    print("\n".join(summary_lines(summary)))
    return 0


def run_sweep_command(args: argparse.Namespace) -> int:
    from studies.sweep import run_sweep, summary_lines

    spec, out = _sweep_spec(args)
    if args.scheduler and args.workers is not None:
        raise ValueError("--workers is for the local pool; the --scheduler's cluster sets its own")
    try:
        if args.scheduler:
            with requires_extra("cluster"):
                from distributed import Client

            with Client(args.scheduler) as client:
                summary = run_sweep(spec, out, client=client, progress=not args.no_progress)
        else:
            summary = run_sweep(spec, out, workers=args.workers, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"interrupted: resume with `catapult sweep --resume {out}`", file=sys.stderr)
        return 130
    except RuntimeError as exc:
        print(f"catapult: {exc}", file=sys.stderr)
        return 1
    for line in summary_lines(summary):
        print(line)
    return 0


def _sweep_spec(args: argparse.Namespace) -> tuple[SweepSpec, Path]:
    """The spec and output file of ``catapult sweep``: from ``--resume``'s saved spec, or from
    ``--spec`` and the other options (which take precedence)."""
    from studies.settings import split_pair
    from studies.sweep import SweepSpec, load_spec, spec_path

    actions = {
        k: getattr(args, k) for k in ("pull", "angle", "yaw") if getattr(args, k) is not None
    }
    if args.resume:
        given = [args.spec, args.scene, args.preset, args.out, args.param, args.set, actions]
        if any(given):
            raise ValueError("--resume takes only --workers, --scheduler and --no-progress")
        saved = spec_path(Path(args.resume))
        if not saved.exists():
            raise ValueError(f"no saved spec {saved} beside {args.resume}")
        return load_spec(saved), Path(args.resume)
    if not args.out:
        raise ValueError("--out is required (or --resume FILE)")
    data = load_spec(Path(args.spec)).to_dict() if args.spec else {}
    data.update({k: getattr(args, k) for k in ("scene", "preset") if getattr(args, k)})
    if "scene" not in data:
        raise ValueError("--scene is required (or --spec FILE with a scene)")
    for key, option, given in (("overrides", "--set", args.set), ("vary", "--param", args.param)):
        data[key] = data.get(key, {}) | dict(split_pair(pair, option) for pair in given)
    data["actions"] = data.get("actions", {}) | actions
    return SweepSpec.from_dict(data), Path(args.out)


def run_train(args: argparse.Namespace) -> int:
    """Train an SB3 policy through rl-zoo3 (``agents.training.train``) and print where it went
    and what it cost."""
    from agents.training import TrainConfig, TrainingInterrupted, train

    config = TrainConfig(
        algo=args.algo,
        out=Path(args.out),
        timesteps=args.timesteps,
        env_id=args.env_id,
        env_kwargs=parse_yaml_pairs(args.env_kwargs, "--env-kwargs"),
        seed=args.seed,
        resume=args.resume,
        trained_agent=args.trained_agent,
        eval_freq=args.eval_freq,
        n_eval_targets=args.eval_targets,
        save_freq=args.save_freq,
        max_wall_s=None if args.max_minutes is None else 60.0 * args.max_minutes,
        conf_file=args.conf_file,
        hyperparams=parse_yaml_pairs(args.hyperparams, "--hyperparams"),
        gym_packages=("catapult_env", "agents.residual", *args.gym_packages),
        progress_bar=not args.no_progress,
    )
    try:
        result = train(config)
    except TrainingInterrupted as stop:
        print(
            f"interrupted after {stop.timesteps} env steps; checkpoint {stop.checkpoint}: "
            f"continue with the same command and --resume",
            file=sys.stderr,
        )
        return 130
    print(f"model: {result.model_path}")
    print(f"{result.timesteps} env steps (simulations), {result.wall_time:.0f} s training")
    if result.last_eval:
        print(
            f"last evaluation: median miss {result.last_eval['median_miss']:.3f} m, "
            f"hit rate {result.last_eval['hit_rate']:.2f}"
        )
    return 0


def run_train_seeds(args: argparse.Namespace) -> int:
    """Train and score several algorithms and seeds as Dask jobs (``studies.seeds``), resumably;
    print each job as it finishes."""
    from studies.seeds import SeedRuns, parse_seeds, train_seeds

    runs = SeedRuns(
        algos=tuple(args.algos),
        seeds=parse_seeds(args.seeds),
        timesteps=args.timesteps,
        env_id=args.env_id,
        env_kwargs=parse_yaml_pairs(args.env_kwargs, "--env-kwargs"),
        hyperparams=parse_yaml_pairs(args.hyperparams, "--hyperparams"),
        eval_freq=args.eval_freq,
        n_eval_targets=args.eval_targets,
        save_freq=args.save_freq,
        n_held_out=args.held_out,
    )

    def done(outcome) -> None:
        print(
            f"{outcome.algo} seed {outcome.seed}: {outcome.status}, {outcome.timesteps} steps, "
            f"{outcome.wall_time:.0f} s training",
            flush=True,
        )

    if args.scheduler and args.workers is not None:
        raise ValueError("--workers is for the local cluster; the --scheduler's sets its own")
    if args.scheduler:
        with requires_extra("cluster"):
            from distributed import Client

        with Client(args.scheduler) as client:
            summary = train_seeds(runs, Path(args.out), client=client, on_done=done)
    else:
        summary = train_seeds(runs, Path(args.out), workers=args.workers, on_done=done)
    for algo, seed in summary.skipped:
        print(f"{algo} seed {seed}: finished and scored before, skipped")
    print(f"held-out scores: {summary.misses}\nlearning curves: {summary.curves}")
    return 0


ALGO_HELP = (
    "the stable-baselines3 algorithm: sac (off-policy, entropy-regularised), "
    "td3 (off-policy, deterministic actor with target smoothing), tqc (sb3-contrib: SAC with "
    "truncated quantile critics; the shipped policy), ppo (on-policy) or ppo_lstm (sb3-contrib's "
    "RecurrentPPO, for the multi-shot env)"
)


def _add_train_parser(sub) -> None:
    train = sub.add_parser(
        "train",
        help="train an SB3 policy (PPO, SAC, TD3) through rl-zoo3",
        description="Train a policy with rl-zoo3's experiment manager in the run directory --out "
        "(docs/rl.md); a killed run continues from its last checkpoint with --resume, and "
        "Ctrl-C saves one first.",
        formatter_class=HelpFormatter,
    )
    train.add_argument(
        "--algo", required=True, choices=["ppo", "ppo_lstm", "sac", "td3", "tqc"], help=ALGO_HELP
    )
    train.add_argument(
        "-n",
        "--timesteps",
        "--n-timesteps",
        type=int,
        help="env steps of the whole run, a loaded agent's included (default: the YAML "
        "n_timesteps)",
    )
    train.add_argument("--out", required=True, help="run directory")
    train.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seeds the algorithm, its networks and the training targets; seed + 1 draws the "
        "evaluation targets",
    )
    resume = train.add_mutually_exclusive_group()
    resume.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoint in --out"
    )
    resume.add_argument(
        "-i",
        "--trained-agent",
        help="continue from this saved model (.zip), with the replay buffer and VecNormalize "
        "statistics saved beside it",
    )
    train.add_argument("--env-id", "--env", default="YCatapult-v0", help="Gymnasium id")
    train.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="env arguments, values read as YAML (e.g. yaw=true pull_range=[0.03,0.2])",
    )
    train.add_argument(
        "-conf",
        "--conf-file",
        help="hyperparameter YAML, rl-zoo3 layout (default: agents/hyperparams/ALGO.yml)",
    )
    train.add_argument(
        "-params",
        "--hyperparams",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override the YAML's entries, values read as YAML (e.g. learning_starts=100)",
    )
    train.add_argument(
        "--gym-packages",
        nargs="*",
        default=[],
        metavar="MODULE",
        help="modules to import that register further env ids (catapult_env and "
        "agents.residual always are)",
    )
    train.add_argument("--eval-freq", type=int, default=1000, help="env steps between evals")
    train.add_argument(
        "--eval-targets", "--eval-episodes", type=int, default=50, help="targets per evaluation"
    )
    train.add_argument("--save-freq", type=int, default=5000, help="env steps between checkpoints")
    train.add_argument(
        "--max-minutes", type=float, help="stop after this much training time (default: none)"
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.set_defaults(run=run_train)


def run_evaluate(args: argparse.Namespace) -> int:
    """Every method on one held-out set of targets (``studies.aiming``), or with ``--task
    multishot`` on one held-out set of multi-shot episodes (``studies.multishot``), resumably."""
    if args.task == "multishot":
        return _evaluate_multishot(args)
    with requires_extra("rl"):
        import gymnasium as gym

    import catapult_env  # noqa: F401  (registers the env ids)
    from agents.base import AimProblem
    from studies.aiming import DEFAULT_METHODS, HELD_OUT_SEED, held_out_targets, make_method, report

    out = output_folder("--out", args.out)
    n_targets = check_int_at_least("targets", args.targets, 1)
    env_id = args.env_id or "YCatapult-v0"
    env_kwargs = parse_yaml_pairs(args.env_kwargs, "--env-kwargs")
    problem = AimProblem.from_env(gym.make(env_id, **env_kwargs))
    specs = _method_names(args.methods, DEFAULT_METHODS)
    methods = [make_method(spec, problem, out) for spec in specs]
    seed = HELD_OUT_SEED if args.seed is None else args.seed
    targets = held_out_targets(problem, n_targets, seed)
    from studies.progress import ProgressBar

    bar = ProgressBar("evaluate", "solve", enabled=not args.no_progress)
    with bar:
        _, text = report(problem, methods, targets, out, bar.update)
    print(text, end="")
    print(f"wrote {out / 'table.md'}, {out / 'comparison.png'}; rows in {out / 'results.jsonl'}")
    return 0


def _evaluate_multishot(args: argparse.Namespace) -> int:
    """The multi-shot comparison (``studies.multishot``) on ``--targets`` held-out episodes."""
    with requires_extra("rl"):
        import gymnasium as gym

    import catapult_env  # noqa: F401  (registers the env ids)
    from studies.multishot import DEFAULT_METHODS, ENV_ID, HELD_OUT_SEED, make_method, report

    out = output_folder("--out", args.out)
    episodes = check_int_at_least("targets", args.targets, 1)
    env_id = args.env_id or ENV_ID
    env_kwargs = parse_yaml_pairs(args.env_kwargs, "--env-kwargs")
    env = gym.make(env_id, **env_kwargs)
    methods = [make_method(name, env) for name in _method_names(args.methods, DEFAULT_METHODS)]
    from studies.progress import ProgressBar

    bar = ProgressBar("evaluate", "episode", enabled=not args.no_progress)
    with bar:
        text = report(
            env,
            methods,
            episodes,
            out,
            seed=HELD_OUT_SEED if args.seed is None else args.seed,
            spec={"env_id": env_id, "env_kwargs": env_kwargs},
            progress=bar.update,
        )
    print(text, end="")
    print(f"wrote {out / 'table.md'}, {out / 'shots.csv'}; rows in {out / 'episodes.jsonl'}")
    return 0


def _method_names(groups: list[str] | None, default: tuple[str, ...]) -> list[str]:
    """``--methods`` values, comma- or space-separated; the task's default without any."""
    if groups is None:
        return list(default)
    return [m for group in groups for m in group.split(",") if m]


def _add_evaluate_parser(sub) -> None:
    from studies import multishot
    from studies.aiming import DEFAULT_METHODS, HELD_OUT_SEED, METHOD_NAMES

    evaluate = sub.add_parser(
        "evaluate",
        help="compare aiming methods on held-out targets (or multi-shot episodes)",
        formatter_class=HelpFormatter,
    )
    evaluate.add_argument("--out", required=True, help="directory of results (resumable)")
    evaluate.add_argument(
        "--task",
        choices=("oneshot", "multishot"),
        default="oneshot",
        help="oneshot: one launch per target (YCatapult-v0); multishot: up to K shots per "
        "episode under hidden parameters and wind (YCatapultMultiShot-v0)",
    )
    evaluate.add_argument(
        "--methods",
        nargs="+",
        help=f"comma- or space-separated, of {', '.join(METHOD_NAMES)}; policies as "
        "KIND:MODEL.zip, e.g. tqc:agents/policies/ycatapult_tqc.zip (default: "
        f"{' '.join(DEFAULT_METHODS)}); with --task multishot, of "
        f"{', '.join(multishot.METHOD_NAMES)}, policy:MODEL.zip or hybrid:MODEL.zip (a "
        "multi-shot policy, alone or its first shot then calibrate; default: "
        f"{' '.join(multishot.DEFAULT_METHODS)})",
    )
    evaluate.add_argument(
        "--targets", "--episodes", type=int, default=200, help="held-out targets or episodes"
    )
    evaluate.add_argument(
        "--seed",
        type=int,
        help=f"seed of the held-out set (default: {HELD_OUT_SEED}; with --task multishot, "
        f"{multishot.HELD_OUT_SEED}, episode i reset with SEED + i)",
    )
    evaluate.add_argument(
        "--env-id",
        help=f"Gymnasium id (default: YCatapult-v0; with --task multishot, {multishot.ENV_ID})",
    )
    evaluate.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="env arguments, values read as YAML",
    )
    evaluate.add_argument("--no-progress", action="store_true", help="no progress bar")
    evaluate.set_defaults(run=run_evaluate)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Adds each option's default to its help where it has one (and the help does not say
    it), and keeps descriptions and epilogs as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        silent = default is None or default is False or default == []
        silent = silent or default is argparse.SUPPRESS
        if silent or "default" in text:
            return text
        return f"{text} (default: %(default)s)"


def version() -> str:
    """The installed package's version."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("elastic-catapult")
    except PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


def settings_epilog() -> str:
    """The ``--set`` keys of both scenes, for the help of ``launch`` and ``sweep``."""
    import textwrap
    from dataclasses import fields

    from physics.scenes.beam import BeamParams
    from physics.scenes.ycatapult import YParams

    lines = ["--set KEY=VALUE keys (SI units, angles in rad):"]
    for scene, params in (("beam", BeamParams), ("y", YParams)):
        names = ", ".join(f.name for f in fields(params))
        lines += textwrap.wrap(
            f"{scene}: {names}", 79, initial_indent="  ", subsequent_indent="    "
        )
    return "\n".join(lines)


def _add_demo_parser(sub) -> None:
    demo = sub.add_parser(
        "demo", help="release a pulled steel beam and plot it", formatter_class=HelpFormatter
    )
    demo.add_argument("--plot", default="demo.png", help="output PNG")
    demo.add_argument("--pull", type=float, default=0.3, help="tip pull-back (m), in (0, 0.5]")
    demo.add_argument("--nodes", type=int, default=50, help="nodes on the beam (>= 3)")
    demo.add_argument(
        "--scheme",
        default="implicit_midpoint",
        choices=["implicit_euler", "implicit_midpoint", "newmark"],
        help="time integrator",
    )
    demo.add_argument("--dt", type=float, default=1e-4, help="time step (s)")
    demo.set_defaults(run=run_demo)


def _add_launch_parser(sub) -> None:
    launch = sub.add_parser(
        "launch",
        help="simulate one launch",
        formatter_class=HelpFormatter,
        epilog=settings_epilog(),
    )
    launch.add_argument("--scene", default="beam", choices=["beam", "y"], help="the catapult")
    launch.add_argument(
        "--preset",
        default="default",
        help="parameter preset: beam default or seed; y default (= paper) or realistic",
    )
    launch.add_argument("--pull", type=float, required=True, help="pull distance (m)")
    launch.add_argument(
        "--angle", type=float, required=True, help="clamp angle (beam) or pull angle (y), deg"
    )
    launch.add_argument("--yaw", type=float, help="y: pull direction towards +y (deg, default 0)")
    launch.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene parameter (repeatable; keys below)",
    )
    launch.add_argument(
        "--target", metavar="X[,Y]", help="a target on the ground (m): the miss is printed"
    )
    launch.add_argument("--json", action="store_true", help="print the result as JSON")
    launch.add_argument("--plot", metavar="FILE.png", help="write a PNG of the launch")
    launch.add_argument("--animate", metavar="FILE.gif", help="y: write a GIF of the launch")
    launch.add_argument(
        "--html",
        metavar="FILE.html",
        help="write an interactive 3-D animation of the launch (one self-contained file)",
    )
    launch.set_defaults(run=run_launch)


def _add_study_parser(sub) -> None:
    study = sub.add_parser(
        "study", help="regenerate a parametric study (CSV + PNG)", formatter_class=HelpFormatter
    )
    study.add_argument("name", choices=["beam", "paper"], help="the beam or the paper (Y) study")
    study.add_argument("--out", default="docs/figures", help="output folder")
    study.add_argument("--quick", action="store_true", help="coarse grids (seconds)")
    study.add_argument(
        "--preset", help="paper study: the Y preset, paper or realistic (default: paper)"
    )
    study.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    study.set_defaults(run=run_study)


def _add_sweep_parser(sub) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="launch over a grid of parameters into a CSV file",
        formatter_class=HelpFormatter,
        epilog=settings_epilog(),
    )
    sweep.add_argument("--scene", choices=["y", "beam"], help="the catapult")
    sweep.add_argument(
        "--preset", help="parameter preset (default: the scene's, y paper and beam default)"
    )
    sweep.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUES",
        help="vary a parameter or action (pull m, angle deg, yaw deg): a,b,c or "
        "start:stop:num[:log] (repeatable; the grid is the product)",
    )
    sweep.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fix a scene parameter (repeatable; keys below)",
    )
    sweep.add_argument("--pull", type=float, help="fixed pull (m; default: y 0.3, beam 0.2)")
    sweep.add_argument(
        "--angle",
        type=float,
        help="fixed clamp angle (beam) or pull angle (y), deg (default: y 45, beam 0)",
    )
    sweep.add_argument("--yaw", type=float, help="y: fixed yaw (deg; default 0)")
    sweep.add_argument("--spec", help="a JSON spec (scene, preset, overrides, actions, vary)")
    sweep.add_argument("--out", help="output CSV (the spec is saved as OUT.spec.json)")
    sweep.add_argument("--resume", metavar="FILE", help="continue the sweep writing FILE")
    sweep.add_argument(
        "--workers", type=int, help=f"local worker processes (default: all {os.cpu_count()} cores)"
    )
    sweep.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    sweep.set_defaults(run=run_sweep_command)


def _add_train_seeds_parser(sub) -> None:
    seeds = sub.add_parser(
        "train-seeds",
        help="train several algorithms and seeds as Dask jobs and score them on held-out targets",
        description="Each (algorithm, seed) is one training run in OUT/ALGO/seed_S, one Dask "
        "job (studies.seeds): a finished run is never retrained, an interrupted one resumes "
        "from its checkpoint; every run is then scored on the held-out targets of catapult "
        "evaluate (OUT/held_out.csv) and the learning curves gathered (OUT/learning_curves.csv).",
        formatter_class=HelpFormatter,
    )
    seeds.add_argument(
        "--algos", nargs="+", required=True, help="ppo, sac, td3, tqc, ppo_lstm (RecurrentPPO)"
    )
    seeds.add_argument(
        "--env-id",
        default="YCatapult-v0",
        choices=("YCatapult-v0", "YCatapultMultiShot-v0", "YCatapultMultiShotResidual-v0"),
        help="the env trained on; multi-shot runs (and residual ones, which correct a "
        "classical solver's shots) are scored on the held-out episodes of "
        "catapult evaluate --task multishot (OUT/held_out_episodes.jsonl)",
    )
    seeds.add_argument("--seeds", default="0-4", help="seeds: 0-4, 0,2,5 or 0-2,7")
    seeds.add_argument("-n", "--timesteps", type=int, required=True, help="env steps of each run")
    seeds.add_argument("--out", required=True, help="folder of the runs and their tables")
    seeds.add_argument(
        "--env-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="training env arguments, values read as YAML (fidelity=launch_map); the scores "
        "are on the full simulator",
    )
    seeds.add_argument(
        "--hyperparams",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override every algorithm's YAML entries, values read as YAML "
        "(learning_rate=lin_1e-3)",
    )
    seeds.add_argument("--eval-freq", type=int, default=1000, help="env steps between evals")
    seeds.add_argument("--eval-targets", type=int, default=50, help="targets per evaluation")
    seeds.add_argument("--save-freq", type=int, default=1000, help="env steps between checkpoints")
    seeds.add_argument("--held-out", type=int, default=200, help="held-out targets per model")
    seeds.add_argument("--workers", type=int, help="local cluster processes (default 1)")
    seeds.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, e.g. tcp://host:8786")
    seeds.set_defaults(run=run_train_seeds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="catapult", description="Elastic catapult simulator")
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (
        _add_demo_parser,
        _add_launch_parser,
        _add_study_parser,
        _add_sweep_parser,
        _add_train_parser,
        _add_train_seeds_parser,
        _add_evaluate_parser,
    ):
        add(sub)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except ValueError as exc:
        parser.exit(2, f"catapult: error: {exc}\n")
    except FileInUseError as exc:
        parser.exit(1, f"catapult: {exc}\n")
    except MissingExtraError as exc:
        parser.exit(1, f"catapult: {exc}\n")


if __name__ == "__main__":
    sys.exit(main())
