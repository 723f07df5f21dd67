"""Parameter sweeps: one launch per point of a grid, written row by row to a CSV file.

A sweep (:class:`SweepSpec`) names a scene (``"y"`` or ``"beam"``), a preset, fixed overrides of
scene parameters and actions, and the names to vary, each with a list of values or a range
``"start:stop:num"`` (``numpy.linspace``) or ``"start:stop:num:log"`` (``numpy.geomspace``); the
grid is the product of the lists, the last name varying fastest. A name is any field of the scene's
parameters (``YParams``, ``BeamParams``; SI units, angles in rad; values typed by the field,
:mod:`studies.settings`) or an action: ``pull`` (m), ``angle`` (deg: the Y catapult's pull angle,
the beam's clamp angle) and, for the Y catapult, ``yaw`` (deg). Unset actions default to the Y
catapult's Table I action (0.3 m at 45 degrees, yaw 0) and, for the beam, the beam studies' 0.2 m
pull on an upright clamp.

:func:`run_sweep` checks every point before it launches any (a bad name, with the valid ones, or a
value out of range raises ValueError), holds the output (an :class:`agents.records.ResultsTable`: a
second sweep on the same file while this one runs stops at once with
:class:`~agents.records.FileInUseError`, naming this process), saves the resolved spec beside the
output as ``FILE.spec.json`` (a sweep with another spec is refused) and writes one CSV row per
launch: the inputs (every action, then the varied parameters), then every
:class:`~physics.launch.LaunchResult` field but the trajectory, vectors as ``_x``, ``_y``, ``_z``
columns, dicts and lists as JSON, and ``wall_time`` (s) measured around the launch. A launch that
fails keeps its row: the scene's status ("failed", "no_release") and message, or status "error"
with the exception. Rows are appended and flushed one by one by the parent process only, so a sweep
stopped at any moment (Ctrl-C, SIGKILL, a lost worker) resumes from its file: rows are keyed by
their input cells, finished points are skipped, and a half-written last line is dropped. Cells hold
one line each (newlines in messages become spaces); floats are written with ``repr``, which reads
back exactly.

Launches run on a local process pool (every core by default) or, given a
``dask.distributed.Client``, on its cluster, whose workers must be able to import this package.
Both run the same function on the same inputs, so their rows are identical but for wall time.
"""

from __future__ import annotations

import itertools
import json
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import closing
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from agents.records import ResultsTable, cell, spec_path
from physics.extras import requires_extra
from physics.launch import LaunchResult
from physics.scenes import SCENES, Scene, SceneParams, get_scene
from physics.validation import check_int_at_least, check_range
from studies.progress import ProgressBar
from studies.settings import Kind, coerce, field_kinds

if TYPE_CHECKING:
    from distributed import Client

VECTOR_FIELDS = ("landing_point", "release_position", "release_velocity")
RESULT_COLUMNS = tuple(
    column
    for f in fields(LaunchResult)
    if f.name != "trajectory"
    for column in ([f"{f.name}_{axis}" for axis in "xyz"] if f.name in VECTOR_FIELDS else [f.name])
)
FAILED_STATUSES = ("failed", "error")
T = TypeVar("T")
PARENT_POLL_S = 0.5  # how often a pool worker checks that the sweep process is alive


@dataclass
class SweepSpec:
    """A sweep: ``scene`` ("y", "beam"); ``preset`` ("default" is the scene's default);
    ``overrides`` of scene parameters (SI); fixed ``actions`` (pull m, angle and yaw deg); and
    ``vary``, name -> list of values or a range string ``"start:stop:num[:log]"``."""

    scene: str
    preset: str = "default"
    overrides: dict[str, Any] = field(default_factory=dict)
    actions: dict[str, float] = field(default_factory=dict)
    vary: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain types, for JSON."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SweepSpec:
        """From :meth:`to_dict`'s layout (a JSON spec file); unknown keys are rejected."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown spec key(s) {sorted(unknown)}; valid: {sorted(known)}")
        return cls(**data)


class Point(NamedTuple):
    """One launch of a sweep."""

    inputs: dict[str, str]  # input column -> cell
    params: SceneParams  # the scene's, e.g. YParams or BeamParams
    actions: dict[str, float]  # pull (m), angle (deg), yaw (deg)


@dataclass(frozen=True)
class Plan:
    """A checked sweep: its resolved spec (overrides typed, every range expanded), the CSV
    columns and the grid points."""

    spec: SweepSpec
    input_columns: tuple[str, ...]
    points: list[Point]

    @property
    def columns(self) -> tuple[str, ...]:
        """Every CSV column: the inputs, then ``RESULT_COLUMNS``."""
        return self.input_columns + RESULT_COLUMNS


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_sweep` did: rows computed now, rows found in the file and skipped, the
    computed rows whose status is "failed" or "error", the computed rows with warnings, and
    the wall time (s)."""

    out: Path
    total: int
    computed: int
    skipped: int
    failures: int
    warned: int
    wall_time: float

    @property
    def launches_per_second(self) -> float:
        return self.computed / self.wall_time if self.wall_time > 0.0 else 0.0


# ----------------------------------------------------------------------------- values and grid
def expand_values(name: str, kind: Kind | type, values: Any) -> list:
    """A list of values, a comma-separated string or a range string, as a list of ``kind``."""
    if isinstance(values, str):
        raw = _range(name, values) if ":" in values else [v.strip() for v in values.split(",")]
    elif isinstance(values, list | tuple):
        raw = list(values)
    else:
        raise ValueError(f"{name}: values must be a list or a string, got {values!r}")
    out = [coerce(name, kind, v) for v in raw]
    if not out:
        raise ValueError(f"{name}: no values")
    if len({cell(v) for v in out}) < len(out):
        raise ValueError(f"{name}: repeated values in {out}")
    return out


def _range(name: str, text: str) -> list[float]:
    """``start:stop:num[:log]``: ``num`` points from start to stop, both included."""
    parts = text.split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
        raise ValueError(f"{name}: a range is start:stop:num or start:stop:num:log, got {text!r}")
    start, stop = (coerce(name, float, p) for p in parts[:2])
    num = check_int_at_least(f"{name} range count", coerce(name, int, parts[2]), 1)
    if len(parts) == 3:
        return np.linspace(start, stop, num).tolist()
    if start <= 0.0 or stop <= 0.0:
        raise ValueError(f"{name}: a log range needs positive ends, got {text!r}")
    return np.geomspace(start, stop, num).tolist()


def plan_sweep(spec: SweepSpec) -> Plan:
    """Check a sweep and list its points, without launching anything.

    Raises ValueError for an unknown scene, preset or name (listing the valid names), a value of
    the wrong type, or a point whose parameters or action the scene rejects.
    """
    info = get_scene(spec.scene)
    kinds = _kinds(info)
    parameters = [f.name for f in fields(info.params_type)]
    unknown = [
        *sorted(set(spec.vary) - set(kinds)),
        *sorted(set(spec.overrides) - set(parameters)),
        *sorted(set(spec.actions) - set(info.action_units)),
    ]
    if unknown:
        raise ValueError(
            f"unknown {spec.scene} sweep name(s) {unknown}; valid: actions "
            f"{list(info.action_units)} "
            f"(pull in m, angles in deg) and parameters {parameters}"
        )
    both = sorted(set(spec.vary) & (set(spec.overrides) | set(spec.actions)))
    if both:
        raise ValueError(f"{both} cannot be both fixed (overrides, actions) and varied")
    resolved = SweepSpec(
        scene=spec.scene,
        preset=spec.preset,
        overrides={k: coerce(k, kinds[k], v) for k, v in spec.overrides.items()},
        actions={k: coerce(k, float, v) for k, v in spec.actions.items()},
        vary={k: expand_values(k, kinds[k], v) for k, v in spec.vary.items()},
    )
    base = _preset(info, spec.preset).with_values(**resolved.overrides)
    varied_params = [k for k in resolved.vary if k not in info.action_units]
    columns = (*info.action_units, *varied_params)
    points = [
        _point(info, base, resolved, dict(zip(resolved.vary, combo, strict=True)), columns)
        for combo in itertools.product(*resolved.vary.values())
    ]
    return Plan(resolved, columns, points)


def _point(
    info: type[Scene], base: SceneParams, spec: SweepSpec, values: dict, columns: tuple
) -> Point:
    """Build and check one grid point."""
    names = info.action_units
    actions = _default_actions(info) | spec.actions
    actions |= {k: v for k, v in values.items() if k in names}
    changes = {k: v for k, v in values.items() if k not in names}
    try:
        params = base.with_values(**changes)
        _check_action(info, params, actions)
    except ValueError as exc:
        where = ", ".join(f"{k}={v!r}" for k, v in values.items())
        raise ValueError(f"at {where}: {exc}") from None
    inputs = actions | changes
    return Point({c: cell(inputs[c]) for c in columns}, params, actions)


def _default_actions(info: type[Scene]) -> dict[str, float]:
    """The scene's default action in the sweep's units (m, angles in deg)."""
    return {k: _from_si(info, k, v) for k, v in info.default_action.items()}


def _from_si(info: type[Scene], name: str, value: float) -> float:
    return math.degrees(value) if info.action_units[name] == "rad" else value


def _check_action(info: type[Scene], params: SceneParams, actions: dict[str, float]) -> None:
    """The checks the scene makes of its action when it launches, the ranges of angles in
    degrees."""
    scene = info(params)
    for name, (lo, hi) in scene.action_bounds().items():
        if info.action_units[name] == "rad":
            check_range(f"{name} (deg)", actions[name], math.degrees(lo), math.degrees(hi))
    scene.check_action(**_si(info, actions))


def _si(info: type[Scene], actions: dict[str, float]) -> dict[str, float]:
    """An action in SI units (angles in rad), in the scene's ``launch`` order."""
    return {
        k: math.radians(actions[k]) if unit == "rad" else actions[k]
        for k, unit in info.action_units.items()
    }


def _preset(info: type[Scene], name: str) -> SceneParams:
    key = info.default_preset if name == "default" else name
    if key not in info.presets:
        raise ValueError(
            f"preset must be one of {sorted({'default', *info.presets})}, got {name!r}"
        )
    return info.presets[key]


def _kinds(info: type[Scene]) -> dict[str, Kind]:
    """Name -> kind, for the actions (float) and every parameter field."""
    return field_kinds(info.params_type, extra=dict.fromkeys(info.action_units, float))


# ----------------------------------------------------------------------------- one launch
def launch_point(scene: str, params: SceneParams, actions: dict[str, float]) -> dict[str, str]:
    """Launch once (pull m, angle and yaw deg) and return the result cells; an exception is a
    row with status "error" and the exception as its message."""
    info = SCENES[scene]
    started = time.perf_counter()
    try:
        result = info(params).launch(**_si(info, actions))
    except Exception as exc:
        result = LaunchResult(scene=scene, status="error", message=f"{type(exc).__name__}: {exc}")
    result.wall_time = time.perf_counter() - started
    return result_cells(result)


def result_cells(result: LaunchResult) -> dict[str, str]:
    """A launch result as cells of ``RESULT_COLUMNS``."""
    cells = {}
    for name, value in result.to_dict().items():
        if name in VECTOR_FIELDS:
            xyz = value if value is not None else [None] * 3
            cells.update({f"{name}_{a}": cell(v) for a, v in zip("xyz", xyz, strict=True)})
        else:
            cells[name] = cell(value)
    return cells


# ----------------------------------------------------------------------------- the file
def load_spec(path: Path) -> SweepSpec:
    """A spec from a JSON file (a saved ``FILE.spec.json`` or one written by hand)."""
    return SweepSpec.from_dict(json.loads(Path(path).read_text()))


def _saved_plan(out: Path, plan: Plan) -> Plan:
    """The plan of the spec saved beside ``out`` where it is this sweep's up to rounding (a
    range such as ``numpy.geomspace`` can differ in its last bit between numpy builds), so
    that its rows, keyed by the saved values, are found; otherwise ``plan``."""
    saved = spec_path(out)
    if not saved.exists():
        return plan
    data = json.loads(saved.read_text())
    if data != plan.spec.to_dict() and _close(data, plan.spec.to_dict()):
        return plan_sweep(SweepSpec.from_dict(data))
    return plan


def _close(a: Any, b: Any) -> bool:
    """Equal nests of dicts and lists, floats equal to 1e-12 relative."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0)
    return a == b and type(a) is type(b)


# ----------------------------------------------------------------------------- running
def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    workers: int | None = None,
    client: Client | None = None,
    progress: bool | ProgressBar = True,
) -> SweepSummary:
    """Run (or resume) a sweep into the CSV file ``out``.

    Launches run on ``workers`` local processes (default: every core) or, given a
    ``dask.distributed.Client``, on its cluster. Every point is checked first (ValueError, see
    :func:`plan_sweep`); points already in ``out`` are skipped. If the sweep stops early (Ctrl-C
    raises KeyboardInterrupt, a lost worker RuntimeError), the rows so far are kept and a rerun
    resumes it. ``progress``: a bar on stderr (True), none (False), or a
    :class:`~studies.progress.ProgressBar` to advance (a study's, across its sweeps).
    """
    started = time.perf_counter()
    out = Path(out)
    if client is not None and workers is not None:
        raise ValueError("workers applies to the local process pool; the cluster sets its own")
    n_workers = check_int_at_least(
        "workers", (os.cpu_count() or 1) if workers is None else workers, 1
    )
    plan = plan_sweep(spec)
    plan = _saved_plan(out, plan)
    table = ResultsTable(
        out, plan.columns, key=plan.input_columns, spec=plan.spec.to_dict(), what="sweep"
    )
    with table:
        todo = [p for p in plan.points if table.get(p.inputs) is None]
        failures = warned = written = 0
        own = not isinstance(progress, ProgressBar)
        bar = ProgressBar("sweep", "launch", bool(progress) and bool(todo)) if own else progress
        bar.expect(len(todo))
        tasks = [(plan.spec.scene, p.params, p.actions) for p in todo]
        inputs = [p.inputs for p in todo]
        rows = _dask_rows(client, tasks) if client is not None else _local_rows(n_workers, tasks)
        try:
            with closing(rows):
                for index, cells in rows:
                    table.append(inputs[index] | cells)
                    written += 1
                    failures += cells["status"] in FAILED_STATUSES
                    warned += cells["warnings"] not in ("", "[]")
                    bar.advance(f"{failures} failed, {warned} with warnings" if own else "")
        except Exception as exc:
            raise RuntimeError(
                f"sweep stopped after {written} of {len(todo)} launches ({exc!r}); the rows "
                f"are in {out}: run it again or `catapult sweep --resume {out}` to resume"
            ) from exc
        finally:
            if own:
                bar.close()
    return SweepSummary(
        out=out,
        total=len(plan.points),
        computed=len(todo),
        skipped=len(plan.points) - len(todo),
        failures=failures,
        warned=warned,
        wall_time=time.perf_counter() - started,
    )


def _local_rows(workers: int, tasks: list[tuple]) -> Iterator[tuple[int, dict[str, str]]]:
    """(task index, result cells) as launches finish on a local process pool."""
    if not tasks:
        return
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(tasks)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
    try:
        futures = {pool.submit(launch_point, *task): k for k, task in enumerate(tasks)}
        for future in as_completed(futures):
            yield futures.pop(future), future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_rows(client: Client, tasks: list[tuple]) -> Iterator[tuple[int, dict[str, str]]]:
    """(task index, result cells) as launches finish on a Dask cluster."""
    return dask_results(client, launch_point, tasks)


def dask_results(
    client: Client, func: Callable[..., T], tasks: Sequence[tuple]
) -> Iterator[tuple[int, T]]:
    """(task index, ``func(*task)``) as the tasks finish on the cluster of ``client``, each
    task run once (``pure=False``); the tasks not yet done are cancelled when the iterator is
    closed or an exception leaves it."""
    with requires_extra("cluster"):
        from distributed import as_completed as dask_completed

    futures = {client.submit(func, *task, pure=False): k for k, task in enumerate(tasks)}
    try:
        for future in dask_completed(futures):
            yield futures.pop(future), future.result()
    finally:
        client.cancel(list(futures))


def _init_worker(parent: int) -> None:
    """Leave Ctrl-C to the sweep process, and exit when it dies (e.g. killed by SIGKILL)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def summary_lines(summary: SweepSummary) -> Iterable[str]:
    """The summary as ``key: value`` lines."""
    yield f"rows: {summary.total} ({summary.computed} computed, {summary.skipped} skipped)"
    yield f"failures: {summary.failures}, launches with warnings: {summary.warned}"
    yield f"wall time: {summary.wall_time:.2f} s ({summary.launches_per_second:.1f} launches/s)"
    yield f"written to: {summary.out}"
