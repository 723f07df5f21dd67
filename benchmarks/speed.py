"""Speed against a baseline revision: engine steps, launches, env steps, sensitivities, start-up.

    python -m benchmarks.speed                       # this tree alone
    python -m benchmarks.speed --against b288c14     # this tree against a git revision
    python -m benchmarks.speed --against-tree DIR    # ... against another checkout
    python -m benchmarks.speed --json                # the same rows as JSON
    python -m benchmarks.speed --quick --case engine:beam2d_n50   # a smoke run in seconds

Cases (``--case``, repeatable; the default is all):

* ``engine:cantilever3d_n51``, ``engine:beam2d_n50``: ms per implicit Euler step (dt 0.01 s, 100
  steps from rest) of the cases of ``benchmarks.engine`` (Py-DiSMech's 3-D rod cantilever; the
  seed's planar steel beam).
* ``launch:y_realistic``, ``launch:y_paper``, ``launch:beam``: ms per launch, from building the
  model to the landing point, of the Y catapult's ``realistic`` and ``paper`` presets and of the
  beam's ``default`` preset, averaged over 4 actions (``benchmarks.speed_worker``'s
  ``Y_ACTIONS``, ``BEAM_ACTIONS``: the paper's or the accuracy benchmark's action, and three
  others across the environments' action boxes, so that no single action decides).
* ``env:YCatapult-v0``, ``env:BeamCatapult-v0``: steps per second (a step of these one-step
  episodes is a reset and a launch) of one environment with its defaults, seeded random actions;
  the same process gives ``peak RSS`` (``resource.getrusage``, a fresh process that made and
  stepped one environment) and ``first call`` (imports, make, first step).
* ``sensitivity:y_realistic``, ``sensitivity:y_paper``: the time of a launch with forward
  sensitivities (``physics.sensitivity.launch_jacobian``) as a multiple of a plain launch of the
  same action, summed over 2 actions.
* ``first call, Y launch``: from a fresh process's start (before ``physics`` is imported) to the
  end of its first launch, with numba's on-disk cache present; ``cold:y_realistic`` the same
  with an empty cache (``NUMBA_CACHE_DIR`` a fresh directory): the compile (not in ``--quick``).

How. Every measurement runs in a fresh worker process (``benchmarks/speed_worker.py``, always the
current tree's, relying only on the APIs its docstring lists, with one thread for numba,
OpenBLAS and OpenMP) whose ``sys.path`` and working directory point at the tree it measures.
``--against REV`` checks REV out in a temporary ``git worktree`` (removed afterwards, with its
numba cache), warms both trees' numba caches and then alternates the two trees case by case,
flipping which goes first every round (AB, BA, AB, ...), so that a noisy shared machine loads
both alike. Each worker makes one untimed first call, then times several repeats. Other load
only ever adds time, so each tree's figure is the fastest repeat over all rounds (as ``timeit``
advises; per action for the launches, then averaged) and the median is reported beside it.
Times are the worker's CPU time (one thread, so the work of one core): on this 2-core shared
machine a 30 ms launch is preempted whenever other processes run, which wall time counts and CPU
time does not; ``--json`` has the wall-time figures too (``wall_best``, ``wall_median``).
``gain`` is how many times better the current tree is: baseline / current for costs (ms, s, MB,
multiples), current / baseline for steps per second.

Results. Each case keeps the numbers it computed (final positions of the engine cases, landing
points, Jacobians, env rewards). ``results`` says whether the two trees agree within
``TOLERANCES`` (1e-6: m for positions, landings and distance rewards; relative to the largest
entry for Jacobians) and whether every repeat of a tree reproduced its first call; otherwise the
row is flagged.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib.metadata
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from benchmarks.speed_worker import spread

HERE = Path(__file__).resolve().parent
WORKER = HERE / "speed_worker.py"
CURRENT_TREE = HERE.parent
THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
WORKER_TIMEOUT_S = 900.0
ROUNDS = 4
QUICK_ROUNDS = 1
# Timed repeats per worker process: a second or so of timing per worker.
REPEATS = {
    "engine:cantilever3d_n51": 8,
    "engine:beam2d_n50": 10,
    "launch:y_realistic": 5,
    "launch:y_paper": 4,
    "launch:beam": 2,
    "env:YCatapult-v0": 3,
    "env:BeamCatapult-v0": 2,
    "sensitivity:y_realistic": 3,
    "sensitivity:y_paper": 3,
}
COLD = "cold:y_realistic"  # measured by the first launch of launch:y_realistic, empty cache
CASES = (*REPEATS, COLD)
# Largest difference of the results between trees (and between repeats of a tree).
TOLERANCES = {"final_q": 1e-6, "landing": 1e-6, "reward": 1e-6, "jacobian": 1e-6}
RELATIVE = {"jacobian"}  # compared relative to the largest entry


# ---------------------------------------------------------------------------- the rows
Statistic = Callable[[list[dict], str], tuple[float, float]]  # (outputs, clock) -> best, median


def pooled(outputs: list[dict], clock: str) -> dict[str, list[float]]:
    """Every sample on ``clock`` of every worker of one tree, by key."""
    out: dict[str, list[float]] = {}
    for o in outputs:
        for key, values in o["samples"][clock].items():
            out.setdefault(key, []).extend(values)
    return out


def per_call(scale: float) -> Statistic:
    """Mean over the keys of each key's fastest (and median) sample, times ``scale``."""

    def stat(outputs: list[dict], clock: str) -> tuple[float, float]:
        samples = pooled(outputs, clock).values()
        best = statistics.fmean(min(s) for s in samples)
        median = statistics.fmean(statistics.median(s) for s in samples)
        return scale * best, scale * median

    return stat


def per_second(outputs: list[dict], clock: str) -> tuple[float, float]:
    steps = pooled(outputs, clock)["step"]
    return 1.0 / min(steps), 1.0 / statistics.median(steps)


def sensitivity_multiple(outputs: list[dict], clock: str) -> tuple[float, float]:
    """Summed over the actions: launch with sensitivities / plain launch."""
    samples = pooled(outputs, clock)

    def total(kind: str, reduce: Callable) -> float:
        return sum(reduce(v) for k, v in samples.items() if k.startswith(kind))

    return (
        total("jacobian", min) / total("launch", min),
        total("jacobian", statistics.median) / total("launch", statistics.median),
    )


def per_process(field: str) -> Statistic:
    """The least and the median of one figure of each worker process (by clock if timed)."""

    def stat(outputs: list[dict], clock: str) -> tuple[float, float]:
        values = [o[field][clock] if isinstance(o[field], dict) else o[field] for o in outputs]
        return min(values), statistics.median(values)

    return stat


@dataclass(frozen=True)
class Row:
    """One line of the table: a figure of the outputs of one case's workers (``source``, by
    default the case named ``name``)."""

    name: str
    label: str
    unit: str
    statistic: Statistic
    source: str = ""
    higher_is_better: bool = False
    checks_results: bool = True

    @property
    def case(self) -> str:
        return self.source or self.name


FIRST_CALL = per_process("first_call_s")
PEAK_RSS = per_process("peak_rss_mb")
ROWS = (
    Row("engine:cantilever3d_n51", "engine step, 3-D cantilever n51", "ms", per_call(1e3)),
    Row("engine:beam2d_n50", "engine step, 2-D beam n50", "ms", per_call(1e3)),
    Row("launch:y_realistic", "launch, Y realistic (4 actions)", "ms", per_call(1e3)),
    Row("launch:y_paper", "launch, Y paper (4 actions)", "ms", per_call(1e3)),
    Row("launch:beam", "launch, beam (4 actions)", "ms", per_call(1e3)),
    Row("env:YCatapult-v0", "YCatapult-v0, one env", "steps/s", per_second, higher_is_better=True),
    Row(
        "env:BeamCatapult-v0",
        "BeamCatapult-v0, one env",
        "steps/s",
        per_second,
        higher_is_better=True,
    ),
    Row(
        "sensitivity:y_realistic",
        "launch + sensitivities, Y realistic",
        "x launch",
        sensitivity_multiple,
    ),
    Row("sensitivity:y_paper", "launch + sensitivities, Y paper", "x launch", sensitivity_multiple),
    Row(
        "first_call:y_realistic",
        "first call, Y launch (cached)",
        "s",
        FIRST_CALL,
        "launch:y_realistic",
        checks_results=False,
    ),
    Row(
        "first_call:YCatapult-v0",
        "first call, YCatapult-v0 make+step",
        "s",
        FIRST_CALL,
        "env:YCatapult-v0",
        checks_results=False,
    ),
    Row(COLD, "first call, Y launch (empty cache)", "s", FIRST_CALL),
    Row(
        "rss:YCatapult-v0",
        "peak RSS, YCatapult-v0 process",
        "MB",
        PEAK_RSS,
        "env:YCatapult-v0",
        checks_results=False,
    ),
    Row(
        "rss:BeamCatapult-v0",
        "peak RSS, BeamCatapult-v0 process",
        "MB",
        PEAK_RSS,
        "env:BeamCatapult-v0",
        checks_results=False,
    ),
)


# ---------------------------------------------------------------------------- results check
def _kind(key: str) -> str:
    return re.sub(r"_\d+$", "", key)


def fingerprint_difference(a: dict, b: dict) -> tuple[float, str]:
    """The largest difference of two fingerprints as a multiple of its tolerance, and where
    (``"landing 3.1e-04"``). A key only one has, or a launch only one completed, is inf."""
    worst, where = 0.0, ""
    for key in sorted(a.keys() | b.keys()):
        if key not in a or key not in b:
            return math.inf, f"{key} missing"
        kind = _kind(key)
        diff = spread(a[key], b[key])
        if kind in RELATIVE and math.isfinite(diff):
            diff /= max((abs(v) for v in a[key]), default=0.0) or 1.0
        excess = diff / TOLERANCES[kind]
        if excess > worst or not where:
            worst, where = excess, f"{kind} {diff:.1e}{' rel' if kind in RELATIVE else ''}"
    return worst, where


def tree_spread(outputs: list[dict]) -> tuple[float, str]:
    """How far a tree's workers and repeats moved from its first worker's results."""
    worst, where = 0.0, ""
    for o in outputs:
        excess = o["repeat_spread"] / min(TOLERANCES.values())
        if excess > worst:
            worst, where = excess, f"repeats {o['repeat_spread']:.1e}"
        excess, at = fingerprint_difference(outputs[0]["fingerprint"], o["fingerprint"])
        if excess > worst:
            worst, where = excess, at
    return worst, where


def results_check(current: list[dict], baseline: list[dict] | None) -> dict:
    """Whether the results agree within ``TOLERANCES`` between the trees and within each."""
    if not all(o["fingerprint"] for o in current + (baseline or [])):
        return {"agree": False, "text": "NO RESULTS recorded"}
    for label, outputs in (("current", current), ("baseline", baseline or [])):
        excess, where = tree_spread(outputs) if outputs else (0.0, "")
        if excess > 1.0:
            return {"agree": False, "text": f"UNSTABLE {label}: {where}"}
    if baseline is None:
        return {"agree": None, "text": "reproducible"}
    excess, where = fingerprint_difference(baseline[0]["fingerprint"], current[0]["fingerprint"])
    if excess > 1.0:
        return {"agree": False, "text": f"DIFFERENT: {where}"}
    return {"agree": True, "text": f"same ({where})"}


# ---------------------------------------------------------------------------- trees and workers
@dataclass(frozen=True)
class Tree:
    """A source tree to measure: ``path`` holds its ``physics`` and ``catapult_env``."""

    label: str
    path: Path
    revision: str


def git(tree: Path, *args: str) -> str:
    out = subprocess.run(["git", "-C", str(tree), *args], capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"git {' '.join(args)} failed in {tree}: {out.stderr.strip()}")
    return out.stdout.strip()


def describe(path: Path) -> str:
    """The commit of a checkout, with ``+changes`` if it has uncommitted changes."""
    try:
        commit = git(path, "rev-parse", "--short", "HEAD")
    except RuntimeError:
        return "not a git tree"
    changed = git(path, "status", "--porcelain", "--untracked-files=no")
    return commit + ("+changes" if changed else "")


@contextlib.contextmanager
def baseline_worktree(revision: str) -> Iterator[Tree]:
    """A temporary ``git worktree`` of ``revision``, removed (with its numba cache) afterwards."""
    try:
        commit = git(CURRENT_TREE, "rev-parse", "--verify", "--quiet", f"{revision}^{{commit}}")
    except RuntimeError:
        raise ValueError(f"--against must name a git revision, got {revision!r}") from None
    with tempfile.TemporaryDirectory(prefix="speed-baseline-") as parent:
        path = Path(parent) / "tree"
        git(CURRENT_TREE, "worktree", "add", "--detach", str(path), commit)
        try:
            yield Tree("baseline", path, f"{revision} ({commit[:10]})")
        finally:
            git(CURRENT_TREE, "worktree", "remove", "--force", str(path))


def run_worker(tree: Tree, cases: list[str], repeats: int, cache_dir: str | None = None) -> dict:
    """One fresh worker process on ``tree``: its JSON output; RuntimeError if it failed."""
    env = dict(os.environ, PYTHONPATH=str(tree.path))
    env.update({name: "1" for name in THREAD_VARIABLES})
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    command = [sys.executable, str(WORKER), str(tree.path), ",".join(cases), str(repeats)]
    out = subprocess.run(
        command, cwd=tree.path, env=env, capture_output=True, text=True, timeout=WORKER_TIMEOUT_S
    )
    if out.returncode:
        raise RuntimeError(
            f"the worker on the {tree.label} tree ({tree.path}) failed on {cases}:\n"
            f"{out.stderr.strip()[-3000:]}"
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def outputs_of(process: dict) -> list[dict]:
    """The per-case outputs of one worker process, each with the process's peak RSS."""
    return [dict(r, peak_rss_mb=process["peak_rss_mb"]) for r in process["results"]]


def measure(
    trees: list[Tree], cases: list[str], rounds: int, repeats: dict[str, int], warm: bool
) -> dict[str, dict[str, list[dict]]]:
    """Outputs by tree label and case: the cold first calls, then ``rounds`` rounds of every
    case on every tree, alternating the trees and flipping their order every round."""
    found: dict[str, dict[str, list[dict]]] = {t.label: {} for t in trees}

    def record(tree: Tree, case: str, process: dict) -> None:
        found[tree.label].setdefault(case, []).extend(outputs_of(process))

    timed = [c for c in cases if c != COLD]
    if COLD in cases:
        for tree in trees:
            _progress(f"cold first call on {tree.label} (compiles with an empty numba cache)")
            with tempfile.TemporaryDirectory(prefix="speed-numba-") as cache:
                record(tree, COLD, run_worker(tree, ["launch:y_realistic"], 0, cache))
    if warm and timed:
        for tree in trees:
            _progress(f"warming the numba cache of {tree.label}")
            run_worker(tree, timed, 0)
    for r in range(rounds):
        order = trees if r % 2 == 0 else trees[::-1]
        for case in timed:
            for tree in order:
                started = time.perf_counter()
                record(tree, case, run_worker(tree, [case], repeats[case]))
                seconds = time.perf_counter() - started
                _progress(f"round {r + 1}/{rounds} {case} on {tree.label}: {seconds:.1f} s")
    return found


def _progress(message: str) -> None:
    print(f"[speed] {message}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- report
def rows_of(found: dict[str, dict[str, list[dict]]], cases: list[str]) -> list[dict]:
    rows = []
    for row in ROWS:
        if row.case not in cases:
            continue
        current = found["current"][row.case]
        baseline = found.get("baseline", {}).get(row.case)
        out = {
            "case": row.name,
            "label": row.label,
            "unit": row.unit,
            "higher_is_better": row.higher_is_better,
            "current": _figures(row, current),
            "baseline": _figures(row, baseline) if baseline else None,
            "gain": None,
            "gain_median": None,
            "results": results_check(current, baseline) if row.checks_results else None,
        }
        if baseline:
            out["gain"] = _gain(row, out["current"]["best"], out["baseline"]["best"])
            out["gain_median"] = _gain(row, out["current"]["median"], out["baseline"]["median"])
        rows.append(out)
    return rows


def _figures(row: Row, outputs: list[dict]) -> dict:
    """The row's figures on CPU time (``best``, ``median``) and on wall time."""
    best, median = row.statistic(outputs, "cpu")
    wall_best, wall_median = row.statistic(outputs, "wall")
    samples = sum(len(v) for v in pooled(outputs, "cpu").values())
    return {
        "best": best,
        "median": median,
        "wall_best": wall_best,
        "wall_median": wall_median,
        "processes": len(outputs),
        "samples": samples,
    }


def _gain(row: Row, current: float, baseline: float) -> float:
    return current / baseline if row.higher_is_better else baseline / current


def machine() -> dict:
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numba": importlib.metadata.version("numba"),
        "numpy": importlib.metadata.version("numpy"),
    }


def _number(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:.0f}" if abs(value) >= 1000 else f"{value:.4g}"


def _gain_text(gain: float | None) -> str:
    return "-" if gain is None else f"{gain:.2f}"


def print_table(rows: list[dict], meta: dict) -> None:
    print(
        f"benchmarks.speed, {meta['date']}, {meta['machine']['cpu']} "
        f"({meta['machine']['cores']} cores), one thread per process, CPU time"
    )
    for label, tree in meta["trees"].items():
        print(f"  {label:<9}{tree['revision']:<28}{tree['path']}")
    print(f"  {meta['command']}")
    print(f"  {meta['rounds']} rounds, load average {meta['load_before']} -> {meta['load_after']}")
    print(
        f"{'case':<38}{'unit':>9}{'current':>10}{'(median)':>10}{'baseline':>10}{'(median)':>10}"
        f"{'gain':>7}  results"
    )
    for r in rows:
        base = r["baseline"] or {}
        results = r["results"]["text"] if r["results"] else "-"
        print(
            f"{r['label']:<38}{r['unit']:>9}{_number(r['current']['best']):>10}"
            f"{_number(r['current']['median']):>10}{_number(base.get('best')):>10}"
            f"{_number(base.get('median')):>10}{_gain_text(r['gain']):>7}  {results}"
        )
    print(
        "gain: baseline / current (current / baseline for steps/s), > 1 when the current tree "
        f"is better; wall time {meta['wall_s']:.0f} s"
    )


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    against = parser.add_mutually_exclusive_group()
    against.add_argument("--against", metavar="REV", help="a git revision to measure beside")
    against.add_argument("--against-tree", metavar="DIR", type=Path, help="a checkout to measure")
    parser.add_argument("--case", action="append", choices=CASES, help="only these (repeatable)")
    parser.add_argument("--rounds", type=int, help=f"rounds of workers (default {ROUNDS})")
    parser.add_argument("--repeats", type=int, help="timed repeats per worker (default per case)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run: one round, one repeat, no warm-up, no cold compile",
    )
    args = parser.parse_args(argv)
    rounds = args.rounds if args.rounds is not None else QUICK_ROUNDS if args.quick else ROUNDS
    if rounds < 1:
        raise ValueError(f"--rounds must be at least 1, got {rounds}")
    if args.repeats is not None and args.repeats < 1:
        raise ValueError(f"--repeats must be at least 1, got {args.repeats}")
    default_cases = [c for c in CASES if not (args.quick and c == COLD)]
    cases = list(dict.fromkeys(args.case)) if args.case else default_cases
    repeats = {c: args.repeats or (1 if args.quick else n) for c, n in REPEATS.items()}

    started = time.perf_counter()
    date = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    load_before = os.getloadavg()
    with contextlib.ExitStack() as stack:
        trees = [Tree("current", CURRENT_TREE, describe(CURRENT_TREE))]
        if args.against:
            trees.append(stack.enter_context(baseline_worktree(args.against)))
        elif args.against_tree:
            path = args.against_tree.resolve()
            if not (path / "physics" / "__init__.py").is_file():
                raise ValueError(f"--against-tree must be a source tree with physics/, got {path}")
            trees.append(Tree("baseline", path, describe(path)))
        found = measure(trees, cases, rounds, repeats, warm=not args.quick)
    rows = rows_of(found, cases)
    meta = {
        "date": date,
        "command": " ".join(["python -m benchmarks.speed", *(argv or sys.argv[1:])]),
        "machine": machine(),
        "trees": {t.label: {"revision": t.revision, "path": str(t.path)} for t in trees},
        "rounds": rounds,
        "repeats": {c: repeats[c] for c in cases if c in repeats},
        "load_before": [round(v, 2) for v in load_before],
        "load_after": [round(v, 2) for v in os.getloadavg()],
        "wall_s": time.perf_counter() - started,
    }
    if args.json:
        print(json.dumps({"meta": meta, "rows": rows}, indent=2))
    else:
        print_table(rows, meta)
    return rows


if __name__ == "__main__":
    main()
