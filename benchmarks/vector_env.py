"""Vector environment speed: one env against the native vector env and Gymnasium's AsyncVectorEnv.

    python -m benchmarks.vector_env                  # table, both env ids
    python -m benchmarks.vector_env --json           # the same rows as JSON
    python -m benchmarks.vector_env --env YCatapult-v0 --rounds 7 --launches 48

Configurations, each with the env id's defaults (fidelity "full"):

* ``single``: one environment in this process; a step is a reset and a launch;
* ``native N=2`` and ``native N=8``: ``gymnasium.make_vec(id, num_envs=N)``, the native vector
  env (``catapult_env.vector``) in 2 worker processes (``--workers``), 1 and 4 slots apiece;
* ``async N=2``: Gymnasium's ``AsyncVectorEnv``, 2 subprocesses (``make_vec(...,
  vectorization_mode="async")``, same-step autoreset, so that every vector step is 2 launches
  there too).

Every process runs one thread (numba, OpenBLAS, OpenMP). Each round feeds every configuration
the same ``--launches`` random launch actions (drawn from a seeded action space, reshaped to N
per vector step), in wall time: a parallel speed-up is a wall-clock figure. ``steps/s`` is
launches (env steps) per second, the median over the rounds; ``x single`` is the median over
the rounds of the configuration's rate divided by the single env's rate of the same round, so
a shared machine's load, which drifts between rounds, divides out; ``range`` is its smallest
and largest round. ``setup`` is the construction (worker start, compiled-kernel cache loads,
the reachable-set grid) and the first step. ``peak RSS`` is the high-water resident set
(``VmHWM``, MB) of each process holding environments: this process after the single env's
rounds, and each worker (for the native env, a worker holding N / 2 environments); Linux only.
``2 busy loops`` is the machine's ceiling in each round, measured between the single env and
the vector envs: two processes running a pure-Python loop side by side, in rate as a multiple
of one loop alone (2 on 2 idle cores; less while other work shares the machine, and then no
vector env can reach 2 either). The header gives the machine, the date and the load average
before and after.
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing
import multiprocessing.pool
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

# One thread in this process and in the subprocesses it forks (the async configuration), set
# before numpy is imported; the native env's workers get the same (catapult_env.vector).
for _name in ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import catapult_env  # noqa: E402, F401  (registers the ids)
from benchmarks.speed import machine  # noqa: E402

ENV_IDS = ("YCatapult-v0", "BeamCatapult-v0")
NATIVE_SLOTS = (2, 8)
ASYNC_ENVS = 2
BUSY_ITERATIONS = 3_000_000  # about 0.2 s of a pure-Python loop


def peak_rss_mb(pid: int | str = "self") -> float | None:
    """``VmHWM`` of a process in MB (None where /proc is not available)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


class Config:
    """One way of running the env id: its label, its slots, a step of N actions, its processes."""

    def __init__(self, label: str, slots: int, make: Callable[[], object]):
        """Make the env and take one untimed step (``setup_s`` counts both: an
        ``AsyncVectorEnv`` builds its sub-environments in the background)."""
        self.label, self.slots = label, slots
        started = time.perf_counter()  # one setup, timed once (it happens once per env)
        self.env = make()
        self.env.reset(seed=0)
        self.env.step(np.zeros(self.env.action_space.shape, dtype=np.float32))
        self.setup_s = time.perf_counter() - started
        self.rates: list[float] = []

    @property
    def vector(self) -> bool:
        return isinstance(self.env, gym.vector.VectorEnv)

    def pids(self) -> list[int | str]:
        if isinstance(self.env, gym.vector.AsyncVectorEnv):
            return [p.pid for p in self.env.processes]
        if self.vector:
            return list(self.env.worker_pids)
        return ["self"]

    def run(self, actions: np.ndarray) -> float:
        """Launches per second over ``actions`` (launches x action dimension)."""
        batches = actions.reshape(-1, self.slots, actions.shape[1])
        started = time.perf_counter()  # one long run over every action: a rate, each round
        for batch in batches:
            if self.vector:
                self.env.step(batch)
            else:
                self.env.reset()
                self.env.step(batch[0])
        rate = len(actions) / (time.perf_counter() - started)
        self.rates.append(rate)
        return rate

    def close(self) -> None:
        self.env.close()


def vector_configs(env_id: str, workers: int) -> list[Config]:
    made = []
    for n in NATIVE_SLOTS:
        made.append(
            Config(
                f"native N={n}",
                n,
                lambda n=n: gym.make_vec(
                    env_id, num_envs=n, vectorization_mode="vector_entry_point", workers=workers
                ),
            )
        )
    made.append(
        Config(
            f"async N={ASYNC_ENVS}",
            ASYNC_ENVS,
            lambda: gym.make_vec(
                env_id,
                num_envs=ASYNC_ENVS,
                vectorization_mode="async",
                vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
            ),
        )
    )
    return made


def busy_loop(iterations: int = BUSY_ITERATIONS) -> float:
    """Wall time (s) of a pure-Python loop: work that only the cores limit."""
    started = time.perf_counter()  # the loop is the workload; the pool runs it in parallel
    total = 0
    for i in range(iterations):
        total += i * i
    return time.perf_counter() - started


def ceiling(pool: multiprocessing.pool.Pool) -> float:
    """What the machine gives 2 processes now: 2 busy loops run side by side, in rate, as a
    multiple of one loop alone."""
    alone = busy_loop()
    started = time.perf_counter()  # two loops side by side, timed once as a whole
    pool.map(busy_loop, [BUSY_ITERATIONS] * 2)
    return 2.0 * alone / (time.perf_counter() - started)


def measure(env_id: str, rounds: int, launches: int, workers: int) -> list[dict]:
    single = Config("single", 1, lambda: gym.make(env_id))
    space = single.env.action_space
    others = vector_configs(env_id, workers)
    ratios: dict[str, list[float]] = {c.label: [] for c in others}
    ceilings = []
    pool = multiprocessing.get_context("spawn").Pool(2)
    try:
        pool.map(busy_loop, [1, 1])
        for k in range(rounds):
            space.seed(k)
            actions = np.stack([space.sample() for _ in range(launches)])
            base = single.run(actions)
            ceilings.append(ceiling(pool))
            for config in others:
                ratios[config.label].append(config.run(actions) / base)
        rows = [_row(env_id, single, [1.0] * rounds, [peak_rss_mb()])]
        rows.append(_ceiling_row(env_id, ceilings))
        for config in others:
            rss = [peak_rss_mb(pid) for pid in config.pids()]
            rows.append(_row(env_id, config, ratios[config.label], rss))
    finally:
        pool.close()
        for config in (single, *others):
            config.close()
    return rows


def _ceiling_row(env_id: str, ceilings: list[float]) -> dict:
    return {
        "env_id": env_id,
        "config": "2 busy loops",
        "slots": None,
        "processes": 2,
        "setup_s": None,
        "steps_per_s": None,
        "fastest_steps_per_s": None,
        "x_single": round(statistics.median(ceilings), 2),
        "x_single_range": [round(min(ceilings), 2), round(max(ceilings), 2)],
        "peak_rss_mb": [],
    }


def _row(env_id: str, config: Config, ratios: list[float], rss: list[float | None]) -> dict:
    return {
        "env_id": env_id,
        "config": config.label,
        "slots": config.slots,
        "processes": len(rss),
        "setup_s": round(config.setup_s, 2),
        "steps_per_s": round(statistics.median(config.rates), 1),
        "fastest_steps_per_s": round(max(config.rates), 1),
        "x_single": round(statistics.median(ratios), 2),
        "x_single_range": [round(min(ratios), 2), round(max(ratios), 2)],
        "peak_rss_mb": [None if r is None else round(r) for r in rss],
    }


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--env", action="append", choices=ENV_IDS, help="env id (repeatable)")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of every configuration")
    parser.add_argument(
        "--launches", type=int, default=32, help="launches per configuration and round"
    )
    parser.add_argument("--workers", type=int, default=2, help="worker processes, native env")
    args = parser.parse_args(argv)
    if args.launches % max(NATIVE_SLOTS) or args.launches < max(NATIVE_SLOTS):
        parser.error(f"--launches must be a positive multiple of {max(NATIVE_SLOTS)}")
    meta = {
        "date": datetime.date.today().isoformat(),
        "machine": machine(),
        "command": " ".join(["python -m benchmarks.vector_env", *sys.argv[1:]]),
        "rounds": args.rounds,
        "launches": args.launches,
        "load_before": [round(v, 2) for v in os.getloadavg()],
    }
    rows = []
    for env_id in args.env or ENV_IDS:
        rows += measure(env_id, args.rounds, args.launches, args.workers)
    meta["load_after"] = [round(v, 2) for v in os.getloadavg()]
    if args.json:
        print(json.dumps({"meta": meta, "rows": rows}, indent=2))
        return rows
    print(
        f"benchmarks.vector_env, {meta['date']}, {meta['machine']['cpu']} "
        f"({meta['machine']['cores']} cores), one thread per process, wall time"
    )
    print(f"  {meta['command']}")
    print(
        f"  {meta['rounds']} rounds of {meta['launches']} launches, load average "
        f"{meta['load_before']} -> {meta['load_after']}"
    )
    print(
        f"{'env':<17}{'config':<13}{'procs':>6}{'setup (s)':>10}{'steps/s':>9}"
        f"{'x single':>10}{'range':>13}  peak RSS (MB)"
    )
    for r in rows:
        lo, hi = r["x_single_range"]
        rss = ", ".join("-" if v is None else str(v) for v in r["peak_rss_mb"])
        setup = "-" if r["setup_s"] is None else f"{r['setup_s']:.2f}"
        rate = "-" if r["steps_per_s"] is None else f"{r['steps_per_s']:.1f}"
        print(
            f"{r['env_id']:<17}{r['config']:<13}{r['processes']:>6}{setup:>10}{rate:>9}"
            f"{r['x_single']:>10.2f}{f'{lo:.2f}-{hi:.2f}':>13}  {rss or '-'}"
        )
    return rows


if __name__ == "__main__":
    main()
