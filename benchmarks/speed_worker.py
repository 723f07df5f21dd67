"""The measuring worker of ``benchmarks.speed``: one fresh process, one source tree.

    python benchmarks/speed_worker.py TREE CASE[,CASE...] REPEATS

``benchmarks.speed`` runs this file, always the current tree's copy, as a script in a fresh
subprocess for every measurement; ``TREE`` (the current tree or a baseline checkout) replaces
the script's directory at the front of ``sys.path``, so ``physics`` and ``catapult_env`` are
imported from ``TREE``. It prints one JSON line: per case the timing samples (s), the results
that must not change (``fingerprint``), the time from the worker's start to the end of its
first call (imports, numba's cache load or compile, the first launch or step) and the
process's peak resident set size.

The same code runs against old trees, so it relies only on these APIs (present at ``b288c14``
and kept since); anything else the benchmark needs is written out here:

* ``physics``: ``Model(network)``, ``model.rest_state()``, ``RodNetwork(planar=...)``,
  ``network.add_rod(section=, material=, start=, end=, n_nodes=[, m1_hint=])``,
  ``network.clamp(rod)``, ``Rectangle(width, thickness)``, ``integrate(model, state, t_end, dt,
  record_energies=False)`` returning ``.n_steps`` and ``.states[-1].q``;
  ``physics.materials.Material(name, youngs_modulus, density, poisson_ratio)`` and
  ``SEED_STEEL``;
* ``physics.scenes.ycatapult``: ``PRESETS``, ``YCatapult(params).launch(pull, angle, yaw)``;
  ``physics.scenes.beam``: ``PRESETS``, ``BeamCatapult(params).launch(pull, angle)``; a launch
  returns ``.status`` (``"ok"`` when it landed), ``.range`` and ``.lateral`` (m);
* ``physics.sensitivity.launch_jacobian(scene, pull, angle, yaw)`` -> ``(result, (2, 3) array)``;
* ``import catapult_env`` registers ``YCatapult-v0`` and ``BeamCatapult-v0`` for
  ``gymnasium.make``; only the Gymnasium API is used on them.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
from collections.abc import Callable, Sequence

# Every sample is taken on both clocks: the process's CPU time (all of it on one thread here),
# which other processes' load hardly changes, and wall time.
CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}
STARTED = {name: clock() for name, clock in CLOCKS.items()}  # before the tree is imported

# Engine cases: the cases of benchmarks/engine.py (dt 0.01 s, implicit Euler), 100 steps a run.
ENGINE_STEPS = 100
ENGINE_DT = 0.01
# Actions (pull m, pull angle deg, yaw deg) inside the environments' default action boxes: the
# paper's action first, then a short low pull, a steep one and a yawed one.
Y_ACTIONS = ((0.3, 45.0, 0.0), (0.1, 20.0, 0.0), (0.2, 55.0, 0.0), (0.25, 35.0, 10.0))
# Beam actions (pull m, clamp angle deg): the accuracy benchmark's case first.
BEAM_ACTIONS = ((0.2, 20.0), (0.1, 10.0), (0.3, 35.0), (0.15, 60.0))
SENSITIVITY_ACTIONS = ((0.3, 45.0, 0.0), (0.25, 35.0, 10.0))
# Environment steps (reset + step of a one-step episode) timed as one block.
ENV_BLOCK = {"YCatapult-v0": 8, "BeamCatapult-v0": 3}
ENV_SEED = 0


def cantilever3d_n51():
    """Py-DiSMech's rod cantilever, as ``benchmarks.engine.cantilever3d_n51``."""
    from physics import Model, Rectangle, RodNetwork
    from physics.materials import Material

    soft = Material("dismech-rod", 2.0e6, 1200.0, 0.5)
    net = RodNetwork(planar=False)
    rod = net.add_rod(
        section=Rectangle(0.02, 0.001),
        material=soft,
        start=[0, 0, 0],
        end=[0.1, 0, 0],
        n_nodes=51,
        m1_hint=[0, 0, 1],
    )
    net.clamp(rod)
    return Model(net)


def beam2d_n50():
    """The seed's planar steel beam, as ``benchmarks.engine.beam2d_n50``."""
    from physics import Model, Rectangle, RodNetwork
    from physics.materials import SEED_STEEL

    net = RodNetwork(planar=True)
    rod = net.add_rod(
        section=Rectangle(0.03, 0.0035), material=SEED_STEEL, start=[0, 0], end=[1.0, 0], n_nodes=50
    )
    net.clamp(rod)
    return Model(net)


ENGINE_MODELS = {"cantilever3d_n51": cantilever3d_n51, "beam2d_n50": beam2d_n50}


def landing(result) -> list[float] | None:
    """(range, lateral) in m of a launch that landed, None otherwise."""
    return [float(result.range), float(result.lateral)] if result.status == "ok" else None


def timed(call: Callable[[], object]) -> tuple[dict[str, float], object]:
    """Seconds of ``call()`` on each clock, and its value."""
    started = {name: clock() for name, clock in CLOCKS.items()}
    out = call()
    return {name: clock() - started[name] for name, clock in CLOCKS.items()}, out


def spread(a: Sequence, b: Sequence) -> float:
    """Largest absolute difference of two nests of numbers (inf where one is None)."""
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    if isinstance(a, (int, float)):
        return abs(a - b)
    if len(a) != len(b):
        return math.inf
    return max((spread(x, y) for x, y in zip(a, b, strict=True)), default=0.0)


class Record:
    """What one case measured: samples (s) by clock and key, the first call, the fingerprint."""

    def __init__(self) -> None:
        self.samples: dict[str, dict[str, list[float]]] = {name: {} for name in CLOCKS}
        self.first_call_s: dict[str, float] | None = None
        self.fingerprint: dict[str, list] = {}
        self.repeat_spread = 0.0  # how far a repeat's results moved from the first call's

    def first(self) -> None:
        if self.first_call_s is None:
            self.first_call_s = {name: clock() - STARTED[name] for name, clock in CLOCKS.items()}

    def add(self, key: str, seconds: dict[str, float], per: int = 1) -> None:
        """One sample of ``key``: ``seconds`` on each clock, divided by ``per``."""
        for name, value in seconds.items():
            self.samples[name].setdefault(key, []).append(value / per)

    def check(self, name: str, value) -> None:
        """Keep the first value of ``name``; later repeats must reproduce it."""
        if name not in self.fingerprint:
            self.fingerprint[name] = value
        else:
            self.repeat_spread = max(self.repeat_spread, spread(self.fingerprint[name], value))


def engine(name: str, repeats: int, rec: Record) -> None:
    from physics import integrate

    model = ENGINE_MODELS[name]()

    def run():
        state = model.rest_state()
        return integrate(model, state, ENGINE_STEPS * ENGINE_DT, ENGINE_DT, record_energies=False)

    out = run()
    rec.first()
    rec.check("final_q", out.states[-1].q.tolist())
    for _ in range(repeats):
        seconds, out = timed(run)
        rec.add("step", seconds, per=out.n_steps)
        rec.check("final_q", out.states[-1].q.tolist())


def _scene_launcher(scene: str) -> tuple[Callable, tuple]:
    """A launch function of one action and the scene's actions."""
    if scene == "beam":
        from physics.scenes.beam import PRESETS, BeamCatapult

        beam = BeamCatapult(PRESETS["default"])
        return (lambda a: beam.launch(a[0], math.radians(a[1]))), BEAM_ACTIONS
    from physics.scenes.ycatapult import PRESETS, YCatapult

    y = YCatapult(PRESETS[scene.removeprefix("y_")])
    return (lambda a: y.launch(a[0], math.radians(a[1]), math.radians(a[2]))), Y_ACTIONS


def launch(scene: str, repeats: int, rec: Record) -> None:
    run, actions = _scene_launcher(scene)
    for i, action in enumerate(actions):
        rec.check(f"landing_{i}", landing(run(action)))
        rec.first()
    for _ in range(repeats):
        for i, action in enumerate(actions):
            seconds, result = timed(lambda a=action: run(a))
            rec.add(f"a{i}", seconds)
            rec.check(f"landing_{i}", landing(result))


def sensitivity(scene: str, repeats: int, rec: Record) -> None:
    from physics.scenes.ycatapult import PRESETS, YCatapult
    from physics.sensitivity import launch_jacobian

    y = YCatapult(PRESETS[scene.removeprefix("y_")])
    calls = [
        (pull, math.radians(angle), math.radians(yaw)) for pull, angle, yaw in SENSITIVITY_ACTIONS
    ]
    for i, args in enumerate(calls):
        rec.check(f"landing_{i}", landing(y.launch(*args)))
        result, jacobian = launch_jacobian(y, *args)
        rec.check(f"jacobian_{i}", jacobian.ravel().tolist())
        rec.first()
    for _ in range(repeats):
        for i, args in enumerate(calls):
            seconds, result = timed(lambda a=args: y.launch(*a))
            rec.add(f"launch_{i}", seconds)
            rec.check(f"landing_{i}", landing(result))
            seconds, (result, jacobian) = timed(lambda a=args: launch_jacobian(y, *a))
            rec.add(f"jacobian_{i}", seconds)
            rec.check(f"jacobian_{i}", jacobian.ravel().tolist())


def env(env_id: str, repeats: int, rec: Record) -> None:
    """Blocks of seeded one-step episodes (reset + step), the same actions in every block."""
    import gymnasium as gym

    import catapult_env  # noqa: F401  (registers the ids)

    environment = gym.make(env_id)

    def reseed() -> None:
        environment.action_space.seed(ENV_SEED)
        environment.reset(seed=ENV_SEED)

    def episodes() -> list[float]:
        rewards = []
        for _ in range(ENV_BLOCK[env_id]):
            environment.reset()
            rewards.append(float(environment.step(environment.action_space.sample())[1]))
        return rewards

    reseed()
    environment.step(environment.action_space.sample())
    rec.first()
    reseed()
    rec.check("reward", episodes())
    for _ in range(repeats):
        reseed()
        seconds, rewards = timed(episodes)
        rec.add("step", seconds, per=ENV_BLOCK[env_id])
        rec.check("reward", rewards)
    environment.close()


KINDS = {"engine": engine, "launch": launch, "sensitivity": sensitivity, "env": env}


def run_case(case: str, repeats: int) -> dict:
    kind, _, name = case.partition(":")
    rec = Record()
    KINDS[kind](name, repeats, rec)
    return {
        "case": case,
        "samples": rec.samples,
        "first_call_s": rec.first_call_s,
        "fingerprint": rec.fingerprint,
        "repeat_spread": rec.repeat_spread,
    }


def main(argv: list[str]) -> None:
    tree, cases, repeats = os.path.abspath(argv[0]), argv[1].split(","), int(argv[2])
    sys.path[0] = tree  # instead of this script's directory: import the tree's packages
    import physics

    if not os.path.abspath(physics.__file__).startswith(os.path.join(tree, "")):
        raise RuntimeError(f"physics was imported from {physics.__file__}, not from {tree}")
    out = [run_case(case, repeats) for case in cases]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux
    print(json.dumps({"tree": tree, "results": out, "peak_rss_mb": peak}))


if __name__ == "__main__":
    main(sys.argv[1:])
