"""Native vector environments: the N launches of a vector step run in parallel worker processes.

``gymnasium.make_vec("catapult_env:YCatapult-v0", num_envs=N)`` (the same for
``BeamCatapult-v0`` and ``YCatapultMultiShot-v0``) builds :class:`YCatapultVectorEnv`
(:class:`BeamCatapultVectorEnv`, :class:`YCatapultMultiShotVectorEnv`), the ids'
``vector_entry_point``; ``vectorization_mode="vector_entry_point"`` names it explicitly.
Before it was registered, ``make_vec`` without a mode built Gymnasium's ``SyncVectorEnv`` with
next-step autoreset: one process, and every second vector step a reset with reward 0.
``vectorization_mode="sync"`` or ``"async"`` still build Gymnasium's vector environments.

Each launch is a Python-level simulation calling compiled kernels, so the launches of a step
run in separate processes: ``workers`` persistent worker processes (default: one per core, at
most ``num_envs``), each holding its own sub-environments (slots ``num_envs / workers`` apiece,
run one after the other) and loading the compiled kernels once. A worker runs one thread:
``NUMBA_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS``
are 1 in its environment (the solves are small; threads in every worker oversubscribe the
cores). Workers are started with the ``spawn`` method: like any ``spawn`` multiprocessing, a
script building the vector env needs the ``if __name__ == "__main__":`` guard, and each
worker imports the script's module first, so keep its top level light. ``workers=0`` runs the
slots in the calling process, one after the other (for tests, debugging, and
``fidelity="launch_map"``, whose steps cost less than a message to a worker).

Semantics: the sub-environments are exactly :class:`~catapult_env.ycatapult_env.YCatapultEnv`,
:class:`~catapult_env.beam_env.BeamCatapultEnv` or
:class:`~catapult_env.multishot.YCatapultMultiShotEnv` built with the keyword arguments given
(``render_mode`` must be None: render a single environment instead), and the vector env
behaves as Gymnasium's ``SyncVectorEnv`` with ``autoreset_mode=AutoresetMode.SAME_STEP`` over
them (``metadata["autoreset_mode"]``):

* every ``step`` is N launches. A sub-environment whose episode ended (every launch ends a
  one-step episode; a multi-shot episode ends on a hit or its last shot) is reset in the same
  step: the returned observation is the next target,
  the launch's own observation and info are ``info["final_obs"]`` (an object array) and
  ``info["final_info"]`` (its ``miss_distance``, ``failed``, ``status``, ...), and the top
  level of ``info`` holds the reset's info (``target``, ``scene_params``). Every key comes
  with its ``_key`` mask of the slots that have it (Gymnasium's vector info convention); a
  failed launch in one slot gets the sub-environment's failure penalty and its
  ``failed``/``status``/``message``, leaves out ``landing_point``, ``miss_distance`` and
  ``release`` (their masks are False there), and leaves the other slots untouched;
* ``reset(seed=s)`` seeds slot ``i`` with ``s + i`` (a list gives one seed per slot), and all
  randomness is the sub-environments' ``np_random``: results depend on the seeds and actions
  only, not on ``workers``, and equal ``SyncVectorEnv``'s. ``options`` go to every slot;
  ``options["reset_mask"]`` (a bool array) resets only the slots it selects;
* ``call``, ``get_attr`` and ``set_attr`` reach the sub-environments as in ``SyncVectorEnv``.

An exception raised in a sub-environment (a bad argument, a bug; a failed launch is not one)
is re-raised by the vector env with the worker's traceback attached; a worker that dies
closes the vector env with a ``RuntimeError``. ``close()`` ends the workers (also on garbage
collection and at exit). ``agents.vec_env.GymnasiumVecEnv`` adapts it to stable-baselines3.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import traceback
from collections.abc import Iterator, Sequence
from multiprocessing.connection import Connection
from numbers import Integral
from typing import Any, ClassVar

import numpy as np
from gymnasium import error as gym_error
from gymnasium import logger as gym_logger
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from catapult_env.base import CatapultEnv
from catapult_env.beam_env import BeamCatapultEnv
from catapult_env.multishot import YCatapultMultiShotEnv
from catapult_env.ycatapult_env import YCatapultEnv
from physics.validation import check_finite_array, check_int_at_least

__all__ = [
    "THREAD_VARIABLES",
    "BeamCatapultVectorEnv",
    "CatapultVectorEnv",
    "YCatapultMultiShotVectorEnv",
    "YCatapultVectorEnv",
]

THREAD_VARIABLES = (
    "NUMBA_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
)
CLOSE_TIMEOUT = 10.0  # s a worker gets to finish its launch and exit before it is terminated


class CatapultVectorEnv(VectorEnv):
    """N sub-environments of ``env_class`` stepped in parallel worker processes, with
    same-step autoreset (the module docstring states the contract).

    Args:
        num_envs: number of sub-environments (slots), >= 1.
        workers: worker processes, 0 to ``num_envs``; 0 runs the slots in this process.
            Default: one per core available to this process, at most ``num_envs``.
        **env_kwargs: the sub-environments' arguments (``render_mode`` must be None).
    """

    env_class: ClassVar[type[CatapultEnv]]
    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": [],
    }

    def __init__(self, num_envs: int = 1, *, workers: int | None = None, **env_kwargs: Any):
        self._groups: list[_Group] = []
        self.closed = True  # until the workers are up
        self.num_envs = check_int_at_least("num_envs", num_envs, 1)
        if workers is None:
            workers = min(self.num_envs, _available_cores())
        workers = check_int_at_least("workers", workers, 0)
        if workers > self.num_envs:
            raise ValueError(f"workers must be 0 to num_envs={self.num_envs}, got {workers}")
        if env_kwargs.get("render_mode") is not None:
            raise ValueError(
                "render_mode must be None for the vector env: after a step the slots are "
                "already reset; render a single env, gym.make(..., render_mode='rgb_array')"
            )
        self.env_kwargs = dict(env_kwargs)
        self.render_mode = None
        counts = [len(part) for part in np.array_split(np.arange(self.num_envs), max(workers, 1))]
        # Slot i of the vector env is slot i - starts[g] of group g.
        self._starts = np.cumsum([0, *counts])
        try:
            self._start_groups(counts, workers > 0)
        except BaseException:
            self.close_extras(terminate=True)
            raise
        self.closed = False

    def _start_groups(self, counts: list[int], in_workers: bool) -> None:
        """Build the sub-environments and read their spaces. A launch map written to a file
        is built by the first worker alone; the others read it once it is complete."""
        if not in_workers:
            self._groups = [_LocalGroup(self.env_class, self.env_kwargs, counts[0])]
        else:
            with _single_threaded_children():
                first = _WorkerGroup(0, self.env_class, self.env_kwargs, counts[0])
                self._groups = [first]
                if self.env_kwargs.get("launch_map_file") is not None:
                    first.wait_ready()
                self._groups += [
                    _WorkerGroup(k, self.env_class, self.env_kwargs, count)
                    for k, count in enumerate(counts[1:], start=1)
                ]
        spaces = [group.wait_ready() for group in self._groups]
        self.single_observation_space, self.single_action_space = spaces[0]
        if any(s != spaces[0] for s in spaces[1:]):
            raise RuntimeError(f"the workers built sub-environments of different spaces: {spaces}")
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._observations = create_empty_array(self.single_observation_space, self.num_envs)

    @property
    def worker_pids(self) -> tuple[int, ...]:
        """Process ids of the workers (empty with ``workers=0``)."""
        return tuple(g.pid for g in self._groups if g.pid is not None)

    # ------------------------------------------------------------------ the vector API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the slots (all, or those of ``options["reset_mask"]``); ``seed=s`` seeds slot
        ``i`` with ``s + i``, a list gives each slot its seed."""
        self._check_open()
        seeds = self._slot_seeds(seed)
        options = dict(options or {})
        mask = _reset_mask(options.pop("reset_mask", None), self.num_envs)
        if _is_int(seed):
            super().reset(seed=int(seed))
        options = options or None
        replies = self._exchange(
            "reset", [(seeds[p].tolist(), options, mask[p].tolist()) for p in self._parts()]
        )
        infos: dict[str, Any] = {}
        observations = list(self._observations)
        for i, reply in enumerate(replies):
            if reply is not None:
                observations[i], info = reply
                infos = self._add_info(infos, info, i)
        self._observations = self._batch(observations)
        return self._observations.copy(), infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One launch in every slot; ended episodes are reset in the same step (their
        launch's observation and info in ``info["final_obs"]`` and ``info["final_info"]``)."""
        self._check_open()
        check_finite_array("actions", actions, self.action_space.shape)
        raw = np.asarray(actions)  # each slot sees the caller's precision, as in SyncVectorEnv
        replies = self._exchange("step", [(raw[part],) for part in self._parts()])
        rewards = np.zeros(self.num_envs)
        terminations = np.zeros(self.num_envs, dtype=bool)
        truncations = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        observations = []
        for i, (obs, reward, terminated, truncated, info, reset) in enumerate(replies):
            rewards[i], terminations[i], truncations[i] = reward, terminated, truncated
            if reset is not None:
                infos = self._add_info(infos, {"final_obs": obs, "final_info": info}, i)
                obs, info = reset
            infos = self._add_info(infos, info, i)
            observations.append(obs)
        self._observations = self._batch(observations)
        return self._observations.copy(), rewards, terminations, truncations, infos

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """``getattr(env, name)(*args, **kwargs)`` in every slot (the attribute itself if it is
        not callable)."""
        return tuple(self._exchange("call", [(name, args, kwargs)] * len(self._groups)))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every slot's sub-environment."""
        return tuple(self._exchange("get_attr", [(name,)] * len(self._groups)))

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``name`` in every slot: to ``values[i]`` for a list or tuple of ``num_envs``
        values, else to ``values`` everywhere."""
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                f"set_attr needs one value per slot ({self.num_envs}), got {len(values)}"
            )
        self._exchange("set_attr", [(name, list(values[part])) for part in self._parts()])

    def render(self) -> None:
        """Nothing to render (``render_mode`` is None): render a single environment."""
        gym_logger.warn("the vector env does not render: render a single env instead")

    def close_extras(self, timeout: float = CLOSE_TIMEOUT, terminate: bool = False) -> None:
        """Close the sub-environments and end the workers; a worker still busy after
        ``timeout`` s, or every worker with ``terminate=True``, is terminated."""
        for group in self._groups:
            group.stop(terminate)
        for group in self._groups:
            group.join(0.0 if terminate else timeout)
        self._groups = []

    def __del__(self) -> None:
        if not getattr(self, "closed", True):
            self.close(terminate=True)

    # ------------------------------------------------------------------ internals
    def _parts(self) -> Iterator[slice]:
        """The slots of each group."""
        for lo, hi in zip(self._starts[:-1], self._starts[1:], strict=True):
            yield slice(int(lo), int(hi))

    def _slot_seeds(self, seed: int | Sequence[int | None] | None) -> np.ndarray:
        """One seed (a Python int, or None) per slot."""
        if seed is None:
            return np.array([None] * self.num_envs, dtype=object)
        if _is_int(seed):
            return np.array([int(seed) + i for i in range(self.num_envs)], dtype=object)
        if (
            isinstance(seed, Sequence)
            and len(seed) == self.num_envs
            and all(s is None or _is_int(s) for s in seed)
        ):
            return np.array([None if s is None else int(s) for s in seed], dtype=object)
        raise ValueError(
            f"seed must be None, an int or a list of {self.num_envs} ints or None, got {seed!r}"
        )

    def _batch(self, observations: list[Any]) -> np.ndarray:
        out = create_empty_array(self.single_observation_space, self.num_envs)
        return concatenate(self.single_observation_space, observations, out)

    def _check_open(self) -> None:
        if self.closed:
            raise gym_error.ClosedEnvironmentError(f"{type(self).__name__} is closed")

    def _exchange(self, command: str, group_args: list[tuple]) -> list[Any]:
        """Send every group its command, then gather the replies slot by slot. A worker
        that died closes the vector env; an exception raised in a slot is re-raised here
        once every group has answered (the others' work is done, the pipes stay in step)."""
        for group, args in zip(self._groups, group_args, strict=True):
            group.send(command, args)
        replies = [group.receive() for group in self._groups]
        for status, value, _ in replies:
            if status == "died":
                self.close(terminate=True)
                raise value
        for status, value, text in replies:
            if status == "error":
                value.add_note(text)
                raise value
        return [slot for _, value, _ in replies for slot in value]


class YCatapultVectorEnv(CatapultVectorEnv):
    """``YCatapult-v0``'s vector entry point: N :class:`YCatapultEnv` launches a step in
    parallel worker processes, same-step autoreset (see :mod:`catapult_env.vector`)."""

    env_class = YCatapultEnv


class BeamCatapultVectorEnv(CatapultVectorEnv):
    """``BeamCatapult-v0``'s vector entry point: N :class:`BeamCatapultEnv` launches a step
    in parallel worker processes, same-step autoreset (see :mod:`catapult_env.vector`)."""

    env_class = BeamCatapultEnv


class YCatapultMultiShotVectorEnv(CatapultVectorEnv):
    """``YCatapultMultiShot-v0``'s vector entry point: N :class:`YCatapultMultiShotEnv`
    episodes, one shot of each a step in parallel worker processes, same-step autoreset (see
    :mod:`catapult_env.vector`)."""

    env_class = YCatapultMultiShotEnv


# ---------------------------------------------------------------------------------- slots
class _Slots:
    """The sub-environments one process holds, and the commands they serve (one result per
    slot, in slot order)."""

    def __init__(self, env_class: type[CatapultEnv], kwargs: dict[str, Any], count: int):
        self.envs = [env_class(**kwargs) for _ in range(count)]

    def spaces(self) -> tuple[Any, Any]:
        return self.envs[0].observation_space, self.envs[0].action_space

    def reset(self, seeds: Sequence, options: dict | None, mask: Sequence[bool]) -> list:
        return [
            env.reset(seed=seed, options=options) if selected else None
            for env, seed, selected in zip(self.envs, seeds, mask, strict=True)
        ]

    def step(self, actions: np.ndarray) -> list[tuple]:
        """(obs, reward, terminated, truncated, info, reset) per slot; ``reset`` is the
        (obs, info) of the same-step reset of an ended episode, else None."""
        replies = []
        for env, action in zip(self.envs, actions, strict=True):
            obs, reward, terminated, truncated, info = env.step(action)
            reset = env.reset() if terminated or truncated else None
            replies.append((obs, reward, terminated, truncated, info, reset))
        return replies

    def call(self, name: str, args: tuple, kwargs: dict) -> list:
        results = []
        for env in self.envs:
            attribute = getattr(env, name)
            results.append(attribute(*args, **kwargs) if callable(attribute) else attribute)
        return results

    def get_attr(self, name: str) -> list:
        return [getattr(env, name) for env in self.envs]

    def set_attr(self, name: str, values: list) -> list:
        for env, value in zip(self.envs, values, strict=True):
            setattr(env, name, value)
        return [None] * len(self.envs)

    def close(self) -> None:
        for env in self.envs:
            env.close()


# A reply: ("ok", per-slot results, ""), ("error", exception, traceback text), or
# ("died", RuntimeError, "") when the worker's process is gone.
Reply = tuple[str, Any, str]


class _Group:
    """Slots run together: in a worker process, or in this process."""

    pid: int | None = None

    def wait_ready(self) -> tuple[Any, Any]:
        raise NotImplementedError

    def send(self, command: str, args: tuple) -> None:
        raise NotImplementedError

    def receive(self) -> Reply:
        raise NotImplementedError

    def stop(self, terminate: bool) -> None:
        raise NotImplementedError

    def join(self, timeout: float) -> None:
        raise NotImplementedError


class _LocalGroup(_Group):
    """All slots in this process, run one after the other when their results are read."""

    def __init__(self, env_class: type[CatapultEnv], kwargs: dict[str, Any], count: int):
        self.slots: _Slots | None = _Slots(env_class, kwargs, count)
        self._request: tuple[str, tuple] | None = None

    def wait_ready(self) -> tuple[Any, Any]:
        return self.slots.spaces()

    def send(self, command: str, args: tuple) -> None:
        self._request = (command, args)

    def receive(self) -> Reply:
        command, args = self._request
        self._request = None
        return _serve_one(self.slots, command, args)

    def stop(self, terminate: bool) -> None:
        if self.slots is not None:
            self.slots.close()
            self.slots = None

    def join(self, timeout: float) -> None:
        pass


class _WorkerGroup(_Group):
    """Slots in a worker process, reached through a pipe."""

    def __init__(
        self, index: int, env_class: type[CatapultEnv], kwargs: dict[str, Any], count: int
    ):
        context = multiprocessing.get_context("spawn")
        self.index = index
        self.conn, child = context.Pipe()
        self.process = context.Process(
            target=_serve,
            args=(child, env_class, kwargs, count),
            name=f"{env_class.__name__}-worker-{index}",
            daemon=True,
        )
        self.process.start()
        child.close()
        self.pid = self.process.pid
        self._pending = True  # the ready message
        self._spaces: tuple[Any, Any] | None = None

    def wait_ready(self) -> tuple[Any, Any]:
        if self._spaces is None:
            status, value, text = self.receive()
            if status == "died":
                raise value
            if status == "error":
                value.add_note(text)
                raise value
            self._spaces = value
        return self._spaces

    def send(self, command: str, args: tuple) -> None:
        try:
            self.conn.send((command, args))
            self._pending = True
        except (BrokenPipeError, ConnectionResetError):
            self._pending = False  # receive() reports the dead worker

    def receive(self) -> Reply:
        try:
            reply = self.conn.recv() if self._pending else None
        except (EOFError, ConnectionResetError):
            reply = None
        self._pending = False
        if reply is None:
            self.process.join(1.0)
            return (
                "died",
                RuntimeError(
                    f"worker {self.index} (pid {self.pid}) of the vector env ended unexpectedly "
                    f"(exit code {self.process.exitcode}); the vector env is closed"
                ),
                "",
            )
        return reply

    def stop(self, terminate: bool) -> None:
        if terminate:
            if self.process.is_alive():
                self.process.terminate()
            return
        with contextlib.suppress(OSError, EOFError):
            if self._pending and self.conn.poll(CLOSE_TIMEOUT):
                self.conn.recv()  # an unread reply, e.g. of a step interrupted by Ctrl-C
            self.conn.send(("close", ()))

    def join(self, timeout: float) -> None:
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join()
        self.conn.close()


def _serve_one(slots: _Slots, command: str, args: tuple) -> Reply:
    """Run one command; an exception becomes an ("error", ...) reply the parent re-raises."""
    try:
        return "ok", getattr(slots, command)(*args), ""
    except Exception as exc:
        return "error", exc, traceback.format_exc()


def _portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a RuntimeError with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _serve(
    conn: Connection, env_class: type[CatapultEnv], kwargs: dict[str, Any], count: int
) -> None:
    """A worker's loop: build the slots, report their spaces, serve commands until "close"
    or until the parent is gone."""
    # Ctrl-C reaches the whole process group: the parent handles it and closes the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        slots = _Slots(env_class, kwargs, count)
    except Exception as exc:
        conn.send(("error", _portable(exc), traceback.format_exc()))
        conn.close()
        return
    conn.send(("ok", slots.spaces(), ""))
    while True:
        try:
            command, args = conn.recv()
        except (EOFError, ConnectionResetError):
            break
        if command == "close":
            break
        status, value, text = _serve_one(slots, command, args)
        try:
            conn.send((status, _portable(value) if status == "error" else value, text))
        except (BrokenPipeError, ConnectionResetError):
            break
        except Exception as exc:  # a result that cannot be pickled
            conn.send(("error", _portable(exc), traceback.format_exc()))
    slots.close()
    conn.close()


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Set the thread counts of numba and the BLAS/OpenMP libraries to 1 in this process's
    environment while workers start, so that they read 1 when they import numpy and numba."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update(dict.fromkeys(THREAD_VARIABLES, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _is_int(value: Any) -> bool:
    return isinstance(value, Integral) and not isinstance(value, bool | np.bool_)


def _available_cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _reset_mask(mask: Any, num_envs: int) -> np.ndarray:
    """``options["reset_mask"]`` checked as Gymnasium's vector envs check it; all slots if
    None."""
    if mask is None:
        return np.ones(num_envs, dtype=bool)
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (num_envs,):
        raise ValueError(
            f"options['reset_mask'] must be a numpy bool array of shape ({num_envs},), got {mask!r}"
        )
    if not mask.any():
        raise ValueError("options['reset_mask'] must select at least one slot")
    return mask
