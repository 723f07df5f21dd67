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
  episodes is a reset and a launch) of one environment in the process, with its defaults and
  seeded random actions, the same ones in every repeat.
* ``sensitivity:y_realistic``, ``sensitivity:y_paper``: the time of a launch with forward
  sensitivities (``physics.scenes.sensitivity.launch_jacobian``) as a multiple of a plain launch
  of the same action, summed over 2 actions.
* From fresh processes (probes): ``first call``, from the process's start (before ``physics`` is
  imported) to the end of its first Y launch (with ``launch:y_realistic``) or of its first env
  step (make included, with ``env:YCatapult-v0``), numba's on-disk cache present; ``peak RSS``
  (``resource.getrusage``) of a process that made and stepped one environment (with the env
  cases); ``cold:y_realistic``: the first Y launch with an empty cache (``NUMBA_CACHE_DIR`` a
  fresh directory), i.e. the compile; once per tree, not in ``--quick``.

How. Every measurement runs in fresh worker processes (``benchmarks/speed_worker.py``, always the
current tree's, relying only on the APIs its docstring lists; one thread for numba, OpenBLAS and
OpenMP) whose ``sys.path`` and working directory point at the tree they measure. ``--against
REV`` checks REV out in a temporary ``git worktree`` (removed afterwards, with its numba cache)
and warms both trees' numba caches. Then every round starts one worker per tree; for each case
both set it up (untimed first calls), and the parent asks them for one timed repeat at a time,
alternating the trees and flipping which goes first (AB BA AB ...), so that the two trees'
repeats are a fraction of a second apart and a noisy shared machine loads both alike; the
probes alternate the same way. Other load only ever adds time, so each tree's figure is its
fastest repeat over all rounds (as ``timeit`` advises; per action or env step, then averaged)
and the median is reported beside it. Times are the worker's CPU time, the work of its one
thread: on this 2-core shared machine a 30 ms launch is preempted whenever other processes run,
which wall time counts and CPU time does not (``--json`` has the wall-time figures too).

``gain`` is how many times better the current tree is: baseline / current for costs (ms, s, MB,
multiples), current / baseline for steps per second, from the two fastest figures; ``paired``
is the median of the same ratio over the pairs of repeats taken side by side, which does not
depend on one lucky repeat: where the two differ, the machine was too noisy to tell.

Results. Each case keeps the numbers it computed (the final state of the engine cases, landing
points, Jacobians, env rewards). ``results`` says whether the two trees agree within
``TOLERANCES`` (1e-6: m (and rad) for states, landings and distance rewards; relative to the
largest entry for Jacobians) and whether every repeat and process of a tree reproduced its
first result; otherwise the row is flagged.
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
from dataclasses import dataclass, field
from pathlib import Path

from benchmarks.speed_worker import spread
from studies.progress import ProgressBar

HERE = Path(__file__).resolve().parent
WORKER = HERE / "speed_worker.py"
CURRENT_TREE = HERE.parent
THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
EXIT_TIMEOUT_S = 60.0
ROUNDS = 5
QUICK_ROUNDS = 1
# Timed repeats per tree and round: about a second of timing each.
REPEATS = {
    "engine:cantilever3d_n51": 10,
    "engine:beam2d_n50": 20,
    "launch:y_realistic": 6,
    "launch:y_paper": 5,
    "launch:beam": 2,
    "env:YCatapult-v0": 4,
    "env:BeamCatapult-v0": 3,
    "sensitivity:y_realistic": 4,
    "sensitivity:y_paper": 4,
}
COLD = "cold:y_realistic"
CASES = (*REPEATS, COLD)
# Probes: fresh processes that set one case up (first call, peak RSS) and exit.
PROBES = ("launch:y_realistic", "env:YCatapult-v0", "env:BeamCatapult-v0")
# Largest difference of the results between trees (and between repeats of a tree).
TOLERANCES = {"final_q": 1e-6, "landing": 1e-6, "reward": 1e-6, "jacobian": 1e-6}
RELATIVE = {"jacobian"}  # compared relative to the largest entry


# ---------------------------------------------------------------------------- the rows
# A record is a worker's answer: a repeat's {"samples": {clock: {key: [s]}}} or a probe's
# {"first_call_s": {clock: s}, "peak_rss_mb": MB}.
Statistic = Callable[[list[dict], str], tuple[float, float]]  # (records, clock) -> best, median


def pooled(records: list[dict], clock: str) -> dict[str, list[float]]:
    """Every sample on ``clock`` of one tree's repeats, by key."""
    out: dict[str, list[float]] = {}
    for r in records:
        for key, values in r["samples"][clock].items():
            out.setdefault(key, []).extend(values)
    return out


def per_call(scale: float) -> Statistic:
    """Mean over the keys of each key's fastest (and median) sample, times ``scale``."""

    def stat(records: list[dict], clock: str) -> tuple[float, float]:
        samples = pooled(records, clock).values()
        best = statistics.fmean(min(s) for s in samples)
        median = statistics.fmean(statistics.median(s) for s in samples)
        return scale * best, scale * median

    return stat


def per_second(records: list[dict], clock: str) -> tuple[float, float]:
    """Steps per second from the mean over the steps of each step's fastest (median) time."""
    best, median = per_call(1.0)(records, clock)
    return 1.0 / best, 1.0 / median


def sensitivity_multiple(records: list[dict], clock: str) -> tuple[float, float]:
    """Summed over the actions: launch with sensitivities / plain launch."""
    samples = pooled(records, clock)

    def total(kind: str, reduce: Callable) -> float:
        return sum(reduce(v) for k, v in samples.items() if k.startswith(kind))

    return (
        total("jacobian", min) / total("launch", min),
        total("jacobian", statistics.median) / total("launch", statistics.median),
    )


def per_process(name: str) -> Statistic:
    """The least and the median of one figure of the probes (by clock if timed)."""

    def stat(records: list[dict], clock: str) -> tuple[float, float]:
        values = [r[name][clock] if isinstance(r[name], dict) else r[name] for r in records]
        return min(values), statistics.median(values)

    return stat


@dataclass(frozen=True)
class Row:
    """One line of the table: a figure of one tree's records of ``source``, the repeats of the
    case named ``name`` unless ``probe`` (the probes of that case)."""

    name: str
    label: str
    unit: str
    statistic: Statistic
    source: str = ""
    probe: bool = False
    higher_is_better: bool = False

    @property
    def key(self) -> str:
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
        probe=True,
    ),
    Row(
        "first_call:YCatapult-v0",
        "first call, YCatapult-v0 make+step",
        "s",
        FIRST_CALL,
        "env:YCatapult-v0",
        probe=True,
    ),
    Row(COLD, "first call, Y launch (empty cache)", "s", FIRST_CALL, probe=True),
    Row(
        "rss:YCatapult-v0",
        "peak RSS, YCatapult-v0 process",
        "MB",
        PEAK_RSS,
        "env:YCatapult-v0",
        probe=True,
    ),
    Row(
        "rss:BeamCatapult-v0",
        "peak RSS, BeamCatapult-v0 process",
        "MB",
        PEAK_RSS,
        "env:BeamCatapult-v0",
        probe=True,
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


def tree_spread(results: list[dict]) -> tuple[float, str]:
    """How far a tree's processes (``results``: one answer to ``close`` each) and their repeats
    moved from its first process's results, as a multiple of the tolerance, and where."""
    worst, where = 0.0, ""
    for r in results:
        excess = r["repeat_spread"] / min(TOLERANCES.values())
        if excess > worst:
            worst, where = excess, f"repeats {r['repeat_spread']:.1e}"
        excess, at = fingerprint_difference(results[0]["fingerprint"], r["fingerprint"])
        if excess > worst:
            worst, where = excess, at
    return worst, where


def results_check(current: list[dict], baseline: list[dict] | None) -> dict:
    """Whether the results agree within ``TOLERANCES`` between the trees and within each
    (``agree`` None without a baseline), and a line for the table."""
    if not all(r["fingerprint"] for r in current + (baseline or [])):
        return {"agree": False, "text": "NO RESULTS recorded"}
    for label, results in (("current", current), ("baseline", baseline or [])):
        excess, where = tree_spread(results) if results else (0.0, "")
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


@dataclass
class Found:
    """One tree's records: repeats by case, probes by case, results of every process by case."""

    repeats: dict[str, list[dict]] = field(default_factory=dict)
    probes: dict[str, list[dict]] = field(default_factory=dict)
    results: dict[str, list[dict]] = field(default_factory=dict)


class Worker:
    """A worker process on one tree, answering one command at a time (a context manager)."""

    def __init__(self, tree: Tree, cache_dir: str | None = None) -> None:
        self.tree = tree
        env = dict(os.environ, PYTHONPATH=str(tree.path))
        env.update({name: "1" for name in THREAD_VARIABLES})
        if cache_dir is not None:
            env["NUMBA_CACHE_DIR"] = cache_dir
        self._log = tempfile.TemporaryFile(mode="w+")  # its stderr, shown if it fails
        self._process = subprocess.Popen(
            [sys.executable, str(WORKER), str(tree.path)],
            cwd=tree.path,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
        )

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc) -> None:
        if self._process.poll() is None:
            self._process.kill()
        self._process.wait()
        self._log.close()

    def ask(self, op: str, case: str | None = None) -> dict:
        """The worker's answer to one command; RuntimeError if it failed."""
        command = {"op": op, "case": case}
        with contextlib.suppress(BrokenPipeError):  # a dead worker: reported below
            self._process.stdin.write(json.dumps(command) + "\n")
            self._process.stdin.flush()
        line = self._process.stdout.readline()
        reply = json.loads(line) if line else {}
        if "error" in reply or not line:
            self._log.seek(0)
            detail = reply.get("error") or self._log.read()[-3000:]
            raise RuntimeError(
                f"the worker on the {self.tree.label} tree ({self.tree.path}) failed on "
                f"{command}:\n{detail.strip()}"
            )
        return reply

    def exit(self) -> float:
        """End the worker; its peak resident set size (MB)."""
        peak = self.ask("exit")["peak_rss_mb"]
        self._process.wait(timeout=EXIT_TIMEOUT_S)
        return peak


def probe(tree: Tree, case: str, found: Found, key: str, cache_dir: str | None = None) -> None:
    """A fresh process that sets ``case`` up and exits: its first call and peak RSS."""
    with Worker(tree, cache_dir) as worker:
        first_call = worker.ask("open", case)["first_call_s"]
        found.results.setdefault(case, []).append(worker.ask("close", case))
        record = {"first_call_s": first_call, "peak_rss_mb": worker.exit()}
    found.probes.setdefault(key, []).append(record)


def alternate(trees: list, first: int) -> list:
    """The trees in turn, starting with ``trees[first % 2]`` (AB for even, BA for odd)."""
    return trees if first % 2 == 0 else trees[::-1]


def measure(
    trees: list[Tree], cases: list[str], rounds: int, repeats: dict[str, int], warm: bool
) -> dict[str, Found]:
    """Every tree's records: the cold first calls, then ``rounds`` rounds of probes and of
    every case's repeats, the trees alternating (see the module docstring)."""
    found = {t.label: Found() for t in trees}
    timed = [c for c in cases if c in REPEATS]
    with ProgressBar("speed", "round") as bar:
        bar.expect(rounds)
        _measure(trees, cases, rounds, repeats, warm, found, timed, bar)
    return found


def _measure(
    trees: list[Tree],
    cases: list[str],
    rounds: int,
    repeats: dict[str, int],
    warm: bool,
    found: dict[str, Found],
    timed: list[str],
    bar: ProgressBar,
) -> None:
    """:func:`measure`'s rounds into ``found``, each advancing ``bar``."""
    if COLD in cases:
        for tree in trees:
            bar.note(f"cold first call on {tree.label} (compiles with an empty numba cache)")
            with tempfile.TemporaryDirectory(prefix="speed-numba-") as cache:
                probe(tree, "launch:y_realistic", found[tree.label], COLD, cache)
    if warm and timed:
        for tree in trees:
            bar.note(f"warming the numba cache of {tree.label}")
            with Worker(tree) as worker:
                for case in timed:
                    worker.ask("open", case)
                worker.exit()
    for r in range(rounds):
        for case in (c for c in PROBES if c in timed):
            for tree in alternate(trees, r):
                probe(tree, case, found[tree.label], case)
        with contextlib.ExitStack() as stack:
            workers = [stack.enter_context(Worker(t)) for t in alternate(trees, r)]
            for case in timed:
                for worker in workers:
                    worker.ask("open", case)
                for k in range(repeats[case]):
                    for worker in alternate(workers, k):
                        record = worker.ask("sample", case)
                        found[worker.tree.label].repeats.setdefault(case, []).append(record)
                for worker in workers:
                    found[worker.tree.label].results.setdefault(case, []).append(
                        worker.ask("close", case)
                    )
            for worker in workers:
                worker.exit()
        bar.advance()


# ---------------------------------------------------------------------------- report
def rows_of(found: dict[str, Found]) -> list[dict]:
    """The table's rows with data in ``found``."""
    rows = []
    for row in ROWS:
        current = _records(row, found["current"])
        if not current:
            continue
        baseline = _records(row, found["baseline"]) if "baseline" in found else None
        out = {
            "case": row.name,
            "label": row.label,
            "unit": row.unit,
            "higher_is_better": row.higher_is_better,
            "current": _figures(row, current),
            "baseline": _figures(row, baseline) if baseline else None,
            "gain": None,
            "paired_gain": None,
            "results": None,
        }
        if baseline:
            out["gain"] = _gain(row, out["current"]["best"], out["baseline"]["best"])
            out["paired_gain"] = statistics.median(
                _gain(row, row.statistic([c], "cpu")[0], row.statistic([b], "cpu")[0])
                for c, b in zip(current, baseline, strict=True)
            )
        if not row.probe:
            out["results"] = results_check(
                found["current"].results[row.key],
                found["baseline"].results[row.key] if baseline else None,
            )
        rows.append(out)
    return rows


def _records(row: Row, found: Found) -> list[dict]:
    return (found.probes if row.probe else found.repeats).get(row.key, [])


def _figures(row: Row, records: list[dict]) -> dict:
    """The row's figures on CPU time (``best``, ``median``) and on wall time."""
    best, median = row.statistic(records, "cpu")
    wall_best, wall_median = row.statistic(records, "wall")
    return {
        "best": best,
        "median": median,
        "wall_best": wall_best,
        "wall_median": wall_median,
        "records": len(records),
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
        f"{'gain':>7}{'paired':>8}  results"
    )
    for r in rows:
        base = r["baseline"] or {}
        results = r["results"]["text"] if r["results"] else "-"
        print(
            f"{r['label']:<38}{r['unit']:>9}{_number(r['current']['best']):>10}"
            f"{_number(r['current']['median']):>10}{_number(base.get('best')):>10}"
            f"{_number(base.get('median')):>10}{_gain_text(r['gain']):>7}"
            f"{_gain_text(r['paired_gain']):>8}  {results}"
        )
    print(
        "gain: baseline / current (current / baseline for steps/s) of the fastest, paired: its "
        "median over side-by-side repeats; > 1 when the current tree is better"
    )
    print(f"wall time {meta['wall_s']:.0f} s")


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    against = parser.add_mutually_exclusive_group()
    against.add_argument("--against", metavar="REV", help="a git revision to measure beside")
    against.add_argument("--against-tree", metavar="DIR", type=Path, help="a checkout to measure")
    parser.add_argument("--case", action="append", choices=CASES, help="only these (repeatable)")
    parser.add_argument("--rounds", type=int, help=f"rounds (default {ROUNDS})")
    parser.add_argument(
        "--repeats", type=int, help="timed repeats per tree and round (default per case)"
    )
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

    started = time.perf_counter()  # the benchmark's own wall time, for its report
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
    rows = rows_of(found)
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
