"""Environment speed: steps per second of the catapult environments, alone and in 2 subprocesses.

    python -m benchmarks.env_speed               # table
    python -m benchmarks.env_speed --json        # the same rows as JSON
    python -m benchmarks.env_speed --steps 40    # more steps per measurement

Every environment id runs with its defaults (fidelity "full") and random actions from a seeded
action space; a step of these one-step episodes is a reset plus a launch. ``single`` is one
environment in this process; ``async x2`` is Gymnasium's ``AsyncVectorEnv`` with 2 subprocesses
that reset in the same step (``AutoresetMode.SAME_STEP``, so every vector step is 2 launches),
counted in environment steps per second. ``setup_s`` is the construction of the first
environment in this process: loading the compiled kernels and the reachable-set grid launches.
One warm-up step precedes each measurement. Every process runs single-threaded (numba and BLAS).
The machine has 2 cores and is shared, so numbers vary by some 10 %.
"""

from __future__ import annotations

import argparse
import json
import os
import time

# One thread per process: the banded solves are small, and BLAS threads in each of several
# subprocesses oversubscribe the cores (with them, 2 subprocesses ran slower than 1 process).
for _name in ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import gymnasium as gym  # noqa: E402

import catapult_env  # noqa: E402, F401  (registers the ids)

ENV_IDS = ("YCatapult-v0", "BeamCatapult-v0")
N_ENVS = 2


def single_rate(env_id: str, steps: int) -> tuple[float, float]:
    """(setup s, steps per second) of one environment."""
    started = time.perf_counter()  # one make, timed once: its cost is the first call's
    env = gym.make(env_id)
    setup = time.perf_counter() - started
    env.action_space.seed(0)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    started = time.perf_counter()  # one long run of many steps: a rate, not a repeat
    for _ in range(steps):
        env.reset()
        env.step(env.action_space.sample())
    rate = steps / (time.perf_counter() - started)
    env.close()
    return setup, rate


def async_rate(env_id: str, steps: int) -> float:
    """Environment steps per second of ``N_ENVS`` subprocess environments."""
    envs = gym.make_vec(
        env_id,
        num_envs=N_ENVS,
        vectorization_mode="async",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
    )
    try:
        envs.action_space.seed(0)
        envs.reset(seed=0)
        envs.step(envs.action_space.sample())
        started = time.perf_counter()  # one long run of many steps: a rate, not a repeat
        for _ in range(steps):
            envs.step(envs.action_space.sample())
        return N_ENVS * steps / (time.perf_counter() - started)
    finally:
        envs.close()


def run(env_id: str, steps: int) -> dict:
    setup, single = single_rate(env_id, steps)
    vector = async_rate(env_id, steps)
    return {
        "env_id": env_id,
        "fidelity": "full",
        "setup_s": round(setup, 2),
        "single_steps_per_s": round(single, 1),
        "async2_steps_per_s": round(vector, 1),
        "speedup": round(vector / single, 2),
        "ms_per_step": round(1e3 / single, 1),
    }


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--steps", type=int, default=20, help="steps per measurement")
    args = parser.parse_args(argv)
    rows = [run(env_id, args.steps) for env_id in ENV_IDS]
    if args.json:
        print(json.dumps(rows, indent=2))
        return rows
    print(
        f"{'env':<18}{'fidelity':>9}{'setup (s)':>11}{'single (steps/s)':>18}"
        f"{'async x2 (steps/s)':>20}{'speedup':>9}{'ms/step':>9}"
    )
    for r in rows:
        print(
            f"{r['env_id']:<18}{r['fidelity']:>9}{r['setup_s']:>11.2f}"
            f"{r['single_steps_per_s']:>18.1f}{r['async2_steps_per_s']:>20.1f}"
            f"{r['speedup']:>9.2f}{r['ms_per_step']:>9.1f}"
        )
    return rows


if __name__ == "__main__":
    main()
