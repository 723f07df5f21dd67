"""The measuring worker of ``benchmarks.speed``: one fresh process on one source tree.

    python benchmarks/speed_worker.py TREE

``benchmarks.speed`` runs this file, always the current tree's copy, as a script; ``TREE`` (the
current tree or a baseline checkout) replaces the script's directory at the front of
``sys.path``, so ``physics`` and ``catapult_env`` are imported from ``TREE``. The worker answers
one JSON command per line on stdin with one JSON line on stdout:

* ``{"op": "open", "case": C}``: set the case up and make its untimed first calls; answers the
  time from the worker's start to the end of its first call (``first_call_s``: imports, numba's
  cache load or compile, the first launch or step; meaningful for the first case a process
  opens);
* ``{"op": "sample", "case": C}``: one timed repeat; answers its seconds by clock and key;
* ``{"op": "close", "case": C}``: answers the case's results (``fingerprint``) and how far any
  repeat moved from them (``repeat_spread``);
* ``{"op": "exit"}``: answers the process's peak resident set size and ends.

An error answers ``{"error": traceback}``.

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
* ``physics.scenes.sensitivity.launch_jacobian(scene, pull, angle, yaw)`` (before it,
  ``physics.sensitivity.launch_jacobian``) -> ``(result, (2, 3) array)``;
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
import traceback
from collections.abc import Callable, Sequence

# Every sample is taken on both clocks: the process's CPU time (all of it on one thread here),
# which leaves out the time other processes hold the core, and wall time.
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
# Environment steps (reset + step of a one-step episode) per repeat.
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
        self.close: Callable[[], None] = lambda: None  # frees what the case holds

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


Sample = Callable[[], None]  # one timed repeat of an open case, recorded in its Record


def engine(name: str, rec: Record) -> Sample:
    """100 implicit Euler steps from rest."""
    from physics import integrate

    model = ENGINE_MODELS[name]()

    def run():
        state = model.rest_state()
        return integrate(model, state, ENGINE_STEPS * ENGINE_DT, ENGINE_DT, record_energies=False)

    rec.check("final_q", run().states[-1].q.tolist())
    rec.first()

    def sample() -> None:
        seconds, out = timed(run)
        rec.add("step", seconds, per=out.n_steps)
        rec.check("final_q", out.states[-1].q.tolist())

    return sample


def _scene_launcher(scene: str) -> tuple[Callable, tuple]:
    """A launch function of one action and the scene's actions."""
    if scene == "beam":
        from physics.scenes.beam import PRESETS, BeamCatapult

        beam = BeamCatapult(PRESETS["default"])
        return (lambda a: beam.launch(a[0], math.radians(a[1]))), BEAM_ACTIONS
    from physics.scenes.ycatapult import PRESETS, YCatapult

    y = YCatapult(PRESETS[scene.removeprefix("y_")])
    return (lambda a: y.launch(a[0], math.radians(a[1]), math.radians(a[2]))), Y_ACTIONS


def launch(scene: str, rec: Record) -> Sample:
    """One launch of every action, each timed on its own."""
    run, actions = _scene_launcher(scene)
    for i, action in enumerate(actions):
        rec.check(f"landing_{i}", landing(run(action)))
        rec.first()

    def sample() -> None:
        for i, action in enumerate(actions):
            seconds, result = timed(lambda a=action: run(a))
            rec.add(f"a{i}", seconds)
            rec.check(f"landing_{i}", landing(result))

    return sample


def sensitivity(scene: str, rec: Record) -> Sample:
    """A plain launch and a launch with sensitivities of every action."""
    from physics.scenes.ycatapult import PRESETS, YCatapult

    try:
        from physics.scenes.sensitivity import launch_jacobian
    except ImportError:  # a revision from before the sensitivities were generic over a scene
        from physics.sensitivity import launch_jacobian

    y = YCatapult(PRESETS[scene.removeprefix("y_")])
    calls = [
        (pull, math.radians(angle), math.radians(yaw)) for pull, angle, yaw in SENSITIVITY_ACTIONS
    ]

    def both(i: int, args: tuple) -> tuple[dict, dict]:
        seconds, result = timed(lambda: y.launch(*args))
        rec.check(f"landing_{i}", landing(result))
        jacobian_seconds, (_, jacobian) = timed(lambda: launch_jacobian(y, *args))
        rec.check(f"jacobian_{i}", jacobian.ravel().tolist())
        return seconds, jacobian_seconds

    for i, args in enumerate(calls):
        both(i, args)
        rec.first()

    def sample() -> None:
        for i, args in enumerate(calls):
            seconds, jacobian_seconds = both(i, args)
            rec.add(f"launch_{i}", seconds)
            rec.add(f"jacobian_{i}", jacobian_seconds)

    return sample


def env(env_id: str, rec: Record) -> Sample:
    """Seeded one-step episodes (reset + step), the same actions in every repeat, each timed
    on its own."""
    import gymnasium as gym

    import catapult_env  # noqa: F401  (registers the ids)

    environment = gym.make(env_id)

    def episode() -> tuple:
        environment.reset()
        return environment.step(environment.action_space.sample())

    def episodes(record: bool) -> None:
        environment.action_space.seed(ENV_SEED)
        environment.reset(seed=ENV_SEED)
        rewards = []
        for i in range(ENV_BLOCK[env_id]):
            seconds, (_, reward, *_) = timed(episode)
            rewards.append(float(reward))
            if record:
                rec.add(f"s{i}", seconds)
        rec.check("reward", rewards)

    environment.action_space.seed(ENV_SEED)
    environment.reset(seed=ENV_SEED)
    environment.step(environment.action_space.sample())
    rec.first()
    episodes(record=False)
    rec.close = environment.close
    return lambda: episodes(record=True)


KINDS = {"engine": engine, "launch": launch, "sensitivity": sensitivity, "env": env}


def answer(command: dict, open_cases: dict[str, tuple[Record, Sample]]) -> dict:
    """The reply to one command (see the module docstring)."""
    op, case = command["op"], command.get("case")
    if op == "open":
        kind, _, name = case.partition(":")
        rec = Record()
        open_cases[case] = (rec, KINDS[kind](name, rec))
        return {"first_call_s": rec.first_call_s}
    if op == "sample":
        rec, sample = open_cases[case]
        rec.samples = {name: {} for name in CLOCKS}
        sample()
        return {"samples": rec.samples}
    if op == "close":
        rec, _ = open_cases.pop(case)
        rec.close()
        return {"fingerprint": rec.fingerprint, "repeat_spread": rec.repeat_spread}
    if op == "exit":
        return {"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    raise ValueError(f"unknown command {command!r}")


def main(tree: str) -> None:
    tree = os.path.abspath(tree)
    sys.path[0] = tree  # instead of this script's directory: import the tree's packages
    replies, sys.stdout = sys.stdout, sys.stderr  # stray prints must not corrupt the replies
    import physics

    if not os.path.abspath(physics.__file__).startswith(os.path.join(tree, "")):
        raise RuntimeError(f"physics was imported from {physics.__file__}, not from {tree}")
    open_cases: dict[str, tuple[Record, Sample]] = {}
    for line in sys.stdin:
        command = json.loads(line)
        try:
            reply = answer(command, open_cases)
        except Exception:
            reply = {"error": traceback.format_exc()}
        print(json.dumps(reply), file=replies, flush=True)
        if command["op"] == "exit":
            break


if __name__ == "__main__":
    main(sys.argv[1])
