"""The launch map as an interpolant: landing point (x, y) over a box of actions.

A :class:`LaunchMap` launches a scene at every node of a regular grid over the action box (e.g.
pull and angle, optionally yaw) and interpolates the landing points with scipy's tensor-product
cubic spline (``RegularGridInterpolator(method="cubic")``). Evaluating it costs microseconds
instead of a full launch, so it serves as a fast environment fidelity and as a surrogate to
invert.

Failed launches are flagged, not interpolated through: a failed node's landing is replaced by
that of the nearest completed node so that the spline stays finite, and every action whose
cell has a failed node among the 4 nodes per axis around it (where a cubic spline's weights
are largest) is reported untrusted by :meth:`LaunchMap.trusted`. Building is resumable: with
``checkpoint``, the grid is saved every ``save_every`` launches and a rerun continues from what
is there.

A map remembers the scene's name and parameters and the box it was built on; :meth:`load`
refuses a file built for different ones. Any scene with ``name``, ``params`` (a dataclass) and
``launch(**action)`` works (the Y catapult, the beam). Units: actions in the scene's units
(m, rad), landing points in m, times in s. ``python -m catapult_cli.launch_map`` tabulates the
error of maps of growing size.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.interpolate import RegularGridInterpolator
from scipy.sparse.linalg import spsolve

from physics.validation import check_finite_array, check_int_at_least

__all__ = ["LaunchMap", "MapError"]

STENCIL = 4  # nodes per axis that a cubic spline's value at a point depends on
BOUNDS_TOLERANCE = 1e-9  # relative slack on the box (rounding of actions at its faces)
FORMAT_VERSION = 1


@dataclass(frozen=True)
class MapError:
    """Distance (m) between the interpolated and the simulated landing point at random actions.

    Attributes:
        median, p95, max: of the distances over the completed launches (m).
        samples: launches made; failures: of those, launches that did not complete.
        untrusted: completed samples the map flags as untrusted (counted in the statistics).
        wall_time: s.
    """

    median: float
    p95: float
    max: float
    samples: int
    failures: int
    untrusted: int
    wall_time: float


class LaunchMap:
    """Landing point (x, y) in m as a cubic spline over a regular grid of actions.

    Build with :meth:`build` (full launches) or :meth:`load`; evaluate with :meth:`landing`.

    Attributes:
        names: action components, in order (the scene's ``launch`` arguments).
        axes: grid values along each component (scene units).
        landings: (n_1, ..., n_d, 2) landing points at the nodes (m); failed nodes hold their
            nearest completed node's landing.
        failed: (n_1, ..., n_d) bool, the nodes whose launch did not complete.
        scene_name, scene_params: what was launched (``params`` as a dict of plain values).
        build_simulations: full launches the build made; build_wall_time: their cost (s).
    """

    def __init__(
        self,
        names: tuple[str, ...],
        axes: tuple[np.ndarray, ...],
        landings: np.ndarray,
        failed: np.ndarray,
        scene_name: str,
        scene_params: Mapping[str, Any],
        build_simulations: int,
        build_wall_time: float,
    ) -> None:
        shape = tuple(len(a) for a in axes)
        if landings.shape != (*shape, 2) or failed.shape != shape:
            raise ValueError(
                f"landings must have shape {(*shape, 2)} and failed {shape}, got "
                f"{landings.shape} and {failed.shape}"
            )
        if failed.all():
            raise ValueError("every launch of the grid failed: there is nothing to interpolate")
        self.names = tuple(names)
        self.axes = tuple(np.asarray(a, float) for a in axes)
        self.failed = np.asarray(failed, bool)
        self.landings = _fill_failed(np.asarray(landings, float), self.failed)
        self.scene_name = scene_name
        self.scene_params = dict(scene_params)
        self.build_simulations = int(build_simulations)
        self.build_wall_time = float(build_wall_time)
        # A direct solve of the spline's coefficients: the default iterative solver stops at a
        # tolerance that caps the accuracy near 1e-5 of the values.
        self._spline = RegularGridInterpolator(
            self.axes, self.landings, method="cubic", solver=spsolve
        )
        # The spline is global, but a node's influence decays by about 4 per node: a cell is
        # untrusted if a failed node lies within the 4 nodes around it.
        self._bad_cell = ndimage.maximum_filter(
            self.failed, size=STENCIL, origin=-1, mode="nearest"
        )

    # ------------------------------------------------------------------ building
    @classmethod
    def build(
        cls,
        scene: Any,
        bounds: Mapping[str, tuple[float, float]],
        points_per_axis: int | Mapping[str, int],
        *,
        checkpoint: str | Path | None = None,
        save_every: int = 50,
        progress: Callable[[int, int], None] | None = None,
    ) -> LaunchMap:
        """Launch ``scene`` at every node of the grid over ``bounds`` and interpolate.

        Args:
            scene: has ``name``, ``params`` (a dataclass) and ``launch(**action)`` returning a
                :class:`~physics.launch.LaunchResult`.
            bounds: (lo, hi) of each action component by name, in order (scene units).
            points_per_axis: nodes per component (>= 4, the cubic stencil), one for all or by
                name.
            checkpoint: npz file to save the partial grid to and to resume from.
            save_every: launches between checkpoint saves.
            progress: called with (launches done, total) after every launch.
        """
        names, axes = _grid_axes(bounds, points_per_axis)
        shape = tuple(len(a) for a in axes)
        params = _plain_params(scene)
        partial = _Partial.start(shape, checkpoint, scene.name, params, names, axes)
        save_every = check_int_at_least("save_every", save_every, 1)
        since_save = 0
        for index in np.ndindex(shape):
            if partial.done[index]:
                continue
            started = time.perf_counter()
            action = {n: float(a[i]) for n, a, i in zip(names, axes, index, strict=True)}
            result = scene.launch(**action)
            partial.wall_time += time.perf_counter() - started
            partial.simulations += 1
            partial.done[index] = True
            if result.status == "ok":
                partial.landings[index] = (result.range, result.lateral)
            else:
                partial.failed[index] = True
            since_save += 1
            if checkpoint is not None and since_save >= save_every:
                partial.save(checkpoint)
                since_save = 0
            if progress is not None:
                progress(int(partial.done.sum()), partial.done.size)
        if checkpoint is not None:
            partial.save(checkpoint)
        return cls(
            names,
            axes,
            partial.landings,
            partial.failed,
            scene.name,
            params,
            partial.simulations,
            partial.wall_time,
        )

    # ------------------------------------------------------------------ evaluation
    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """(lo, hi) of each action component (scene units)."""
        return {n: (float(a[0]), float(a[-1])) for n, a in zip(self.names, self.axes, strict=True)}

    def landing(self, actions: Any) -> np.ndarray:
        """Interpolated landing point(s) (x, y) in m of action vector(s) (..., d) in the box;
        returns (..., 2). Raises ValueError for actions outside the box."""
        points = self._check_actions(actions)
        return self._evaluate(points, None)

    def jacobian(self, actions: Any) -> np.ndarray:
        """Derivatives of the interpolated landing point: (..., 2, d), d(x, y)/d(action)."""
        points = self._check_actions(actions)
        columns = []
        for k in range(len(self.names)):
            nu = np.zeros(len(self.names), dtype=int)
            nu[k] = 1
            columns.append(self._evaluate(points, nu))
        return np.stack(columns, axis=-1)

    def _evaluate(self, points: np.ndarray, nu: np.ndarray | None) -> np.ndarray:
        flat = points.reshape(-1, len(self.names))
        return self._spline(flat, nu=nu).reshape(*points.shape[:-1], 2)

    def trusted(self, actions: Any) -> np.ndarray:
        """Bool (...,): whether the interpolant at each action uses completed launches only."""
        points = self._check_actions(actions)
        cells = []
        for k, axis in enumerate(self.axes):
            cell = np.searchsorted(axis, points[..., k], side="right") - 1
            cells.append(np.clip(cell, 0, len(axis) - 2))
        return ~self._bad_cell[tuple(cells)]

    def error(self, scene: Any, samples: int, seed: int = 0) -> MapError:
        """Interpolation error against fresh full launches of ``scene`` at ``samples`` actions
        drawn uniformly in the box (``numpy.random.default_rng(seed)``)."""
        self.check_scene(scene)
        samples = check_int_at_least("samples", samples, 1)
        rng = np.random.default_rng(seed)
        lo, hi = (np.array(v) for v in zip(*self.bounds.values(), strict=True))
        actions = lo + (hi - lo) * rng.random((samples, len(self.names)))
        started = time.perf_counter()
        distances, untrusted, failures = [], 0, 0
        for action in actions:
            result = scene.launch(**dict(zip(self.names, action.tolist(), strict=True)))
            if result.status != "ok":
                failures += 1
                continue
            guess = self.landing(action)
            distances.append(math.hypot(guess[0] - result.range, guess[1] - result.lateral))
            untrusted += int(not self.trusted(action))
        wall = time.perf_counter() - started
        if not distances:
            raise ValueError(f"none of the {samples} sample launches completed")
        d = np.array(distances)
        return MapError(
            float(np.median(d)),
            float(np.percentile(d, 95)),
            float(d.max()),
            samples,
            failures,
            untrusted,
            wall,
        )

    def check_scene(self, scene: Any, bounds: Mapping[str, tuple[float, float]] | None = None):
        """Raise ValueError unless ``scene`` (and ``bounds``, if given) are what the map was
        built for."""
        if scene.name != self.scene_name or _plain_params(scene) != self.scene_params:
            changed = sorted(
                k
                for k, v in _plain_params(scene).items()
                if self.scene_params.get(k, object()) != v
            )
            raise ValueError(
                f"the launch map was built for scene {self.scene_name!r} with other parameters "
                f"(differing: {changed or 'the scene'}); rebuild it for this scene"
            )
        if bounds is not None and not _same_bounds(bounds, self.bounds):
            raise ValueError(
                f"the launch map was built for bounds {self.bounds}, not {dict(bounds)}; "
                "rebuild it for these bounds"
            )

    def _check_actions(self, actions: Any) -> np.ndarray:
        points = check_finite_array("actions", actions)
        if points.ndim == 0 or points.shape[-1] != len(self.names):
            raise ValueError(
                f"actions must have shape (..., {len(self.names)}) ({', '.join(self.names)}), "
                f"got shape {points.shape}"
            )
        for k, (name, axis) in enumerate(zip(self.names, self.axes, strict=True)):
            lo, hi = axis[0], axis[-1]
            slack = BOUNDS_TOLERANCE * max(hi - lo, abs(hi), abs(lo))
            values = points[..., k]
            if np.any(values < lo - slack) or np.any(values > hi + slack):
                raise ValueError(
                    f"actions[..., {k}] ({name}) must be in [{lo:g}, {hi:g}], got values from "
                    f"{values.min():g} to {values.max():g}"
                )
            points[..., k] = np.clip(values, lo, hi)
        return points

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        """Write the map to an npz file (grid, landings, flags, scene parameters, cost)."""
        np.savez(
            path,
            **_meta(self.scene_name, self.scene_params, self.names, self.axes),
            landings=self.landings,
            failed=self.failed,
            done=np.ones_like(self.failed),
            build_simulations=self.build_simulations,
            build_wall_time=self.build_wall_time,
        )

    @classmethod
    def load(
        cls,
        path: str | Path,
        scene: Any | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
    ) -> LaunchMap:
        """Read a map written by :meth:`save`; with ``scene`` and/or ``bounds``, raise
        ValueError if it was built for others. A partial build (a checkpoint) is refused."""
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("version") != FORMAT_VERSION:
                raise ValueError(f"{path}: not a launch map file of format {FORMAT_VERSION}")
            if not data["done"].all():
                raise ValueError(f"{path} is a partial build: resume it with LaunchMap.build")
            axes = tuple(data[f"axis_{k}"] for k in range(len(meta["names"])))
            launch_map = cls(
                tuple(meta["names"]),
                axes,
                data["landings"],
                data["failed"],
                meta["scene_name"],
                meta["scene_params"],
                int(data["build_simulations"]),
                float(data["build_wall_time"]),
            )
        if scene is not None:
            launch_map.check_scene(scene, bounds)
        elif bounds is not None and not _same_bounds(bounds, launch_map.bounds):
            raise ValueError(f"{path} was built for bounds {launch_map.bounds}, not {dict(bounds)}")
        return launch_map


# ---------------------------------------------------------------------------------- internals
@dataclass
class _Partial:
    """A grid being launched: what is done so far, for checkpoints."""

    landings: np.ndarray
    failed: np.ndarray
    done: np.ndarray
    simulations: int
    wall_time: float
    meta: dict[str, Any]

    @classmethod
    def start(cls, shape, checkpoint, scene_name, params, names, axes) -> _Partial:
        meta = _meta(scene_name, params, names, axes)
        if checkpoint is not None and Path(checkpoint).exists():
            with np.load(checkpoint) as data:
                if not _same_meta(data, meta):
                    raise ValueError(
                        f"checkpoint {checkpoint} was written for another scene, box or grid; "
                        "delete it or pass another path"
                    )
                return cls(
                    data["landings"].copy(),
                    data["failed"].copy(),
                    data["done"].copy(),
                    int(data["build_simulations"]),
                    float(data["build_wall_time"]),
                    meta,
                )
        return cls(
            np.zeros((*shape, 2)), np.zeros(shape, bool), np.zeros(shape, bool), 0, 0.0, meta
        )

    def save(self, path: str | Path) -> None:
        np.savez(
            path,
            **self.meta,
            landings=self.landings,
            failed=self.failed,
            done=self.done,
            build_simulations=self.simulations,
            build_wall_time=self.wall_time,
        )


def _same_meta(data: Any, meta: Mapping[str, Any]) -> bool:
    if str(data["meta"]) != str(meta["meta"]):
        return False
    return all(np.array_equal(data[k], v) for k, v in meta.items() if k != "meta")


def _meta(scene_name, params, names, axes) -> dict[str, Any]:
    info = {
        "version": FORMAT_VERSION,
        "scene_name": scene_name,
        "scene_params": dict(params),
        "names": list(names),
    }
    return {"meta": np.array(json.dumps(info)), **{f"axis_{k}": a for k, a in enumerate(axes)}}


def _grid_axes(bounds, points_per_axis) -> tuple[tuple[str, ...], tuple[np.ndarray, ...]]:
    names = tuple(bounds)
    if not names:
        raise ValueError("bounds must name at least one action component")
    if isinstance(points_per_axis, Mapping):
        missing = set(names) - set(points_per_axis)
        if missing:
            raise ValueError(f"points_per_axis lacks {sorted(missing)}")
        counts = [points_per_axis[n] for n in names]
    else:
        counts = [points_per_axis] * len(names)
    axes = []
    for name, count in zip(names, counts, strict=True):
        n = check_int_at_least(f"points_per_axis[{name!r}]", count, STENCIL)
        lo, hi = (float(v) for v in bounds[name])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds[{name!r}] must be finite (lo, hi) with lo < hi, got {lo, hi}")
        axes.append(np.linspace(lo, hi, n))
    return names, tuple(axes)


def _plain_params(scene: Any) -> dict[str, Any]:
    """The scene's parameters as JSON values (what a file stores and compares)."""
    return json.loads(json.dumps(asdict(scene.params)))


def _same_bounds(a: Mapping[str, tuple[float, float]], b: Mapping[str, tuple[float, float]]):
    if list(a) != list(b):
        return False
    return all(np.allclose(a[k], b[k], rtol=BOUNDS_TOLERANCE, atol=0.0) for k in a)


def _fill_failed(landings: np.ndarray, failed: np.ndarray) -> np.ndarray:
    """Landings with each failed node's replaced by its nearest completed node's."""
    if not failed.any():
        return landings.copy()
    nearest = ndimage.distance_transform_edt(failed, return_distances=False, return_indices=True)
    return landings[tuple(nearest)]
