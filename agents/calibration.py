"""The calibrating multi-shot solver: estimate the hidden parameters from the shots so far, then
aim the calibrated model.

The shooter of ``YCatapultMultiShot-v0`` knows the catapult's nominal parameters and the prior
ranges of those it does not know: the band's Young's modulus ``E``, the bird's mass ``m`` and
the wind's downrange and cross components ``w_x``, ``w_y`` (:data:`PARAMETERS`). Before each
shot, :class:`CalibratingSolver`

1. estimates ``theta = (E, m, w_x, w_y)`` by regularised least squares on the shots that landed,
   ``min sum_i |L(a_i; theta) - l_i|^2 / s^2 + lambda^2 |z|^2``, ``z`` the parameters scaled to
   the prior box (``theta = centre + half_width z``, ``-1 <= z <= 1``), ``s`` the observation
   scale (m) and ``lambda`` the prior's weight: a Gaussian prior of one half-width's standard
   deviation at the box's centre, in a maximum a posteriori estimate. ``L(a; theta)`` and its
   derivatives with respect to ``theta`` are one simulation of each shot's action with forward
   sensitivities (``physics.scenes.sensitivity.launch_sensitivities(..., parameters=True)``)
   per Gauss-Newton iterate (``scipy.optimize.least_squares``, trust-region reflective inside
   the box). Before any landing the estimate is the prior's centre (the nominal model).
2. aims the model with the estimate (:class:`~agents.classical.NewtonSolver` with exact
   derivatives on the pull and the yaw, at the first shot's pull angle, started from the last
   shot that landed).

With one shot, two observations cannot fix four parameters: the prior picks among those that
explain the landing, and any of them predicts the landings of nearby actions well, which is all
the next shot needs. Each further shot adds two observations.

Every simulation the solver makes is charged (:meth:`~agents.multishot.MultiShotSolver.charge`
for the calibration's, the aiming solves' own counts); the shots fired are the episode's.

Units: Pa, kg, m/s, m, rad.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from agents.base import AimProblem
from agents.classical import NewtonSolver
from agents.multishot import MultiShotSolver, ShotHistory
from physics.launch import LaunchError, NotDifferentiableError
from physics.scenes.base import SceneParams
from physics.scenes.sensitivity import launch_sensitivities
from physics.validation import check_int_at_least, check_positive

__all__ = ["PARAMETERS", "CalibratingSolver", "Calibration", "default_bounds"]

# The estimated parameters, in the order of the sensitivities' columns (Pa, kg, m/s, m/s).
PARAMETERS = ("string_youngs_modulus", "bird_mass", "wind_x", "wind_y")
MAX_FITS = 10  # Gauss-Newton iterates (each one simulation per landed shot) per estimate


def default_bounds(
    params: SceneParams,
    modulus_range: tuple[float, float] = (0.7, 1.3),
    mass_range: tuple[float, float] = (0.7, 1.3),
    tail_wind_range: tuple[float, float] = (-3.0, 3.0),
    cross_wind_range: tuple[float, float] = (-3.0, 3.0),
) -> dict[str, tuple[float, float]]:
    """The prior box of :data:`PARAMETERS`: the band's modulus and the bird's mass as factors of
    ``params``' (the nominal scene's), the wind components in m/s (the defaults of
    ``YCatapultMultiShot-v0``)."""
    e_mod, mass = params.string_youngs_modulus, params.bird_mass  # type: ignore[attr-defined]
    return {
        "string_youngs_modulus": (modulus_range[0] * e_mod, modulus_range[1] * e_mod),
        "bird_mass": (mass_range[0] * mass, mass_range[1] * mass),
        "wind_x": tuple(tail_wind_range),
        "wind_y": tuple(cross_wind_range),
    }


@dataclass(frozen=True)
class Calibration:
    """One estimate of the hidden parameters.

    Attributes:
        values: by :data:`PARAMETERS` name (Pa, kg, m/s, m/s).
        shots: how many landed shots it fitted.
        residual: RMS of the fitted landings' misses of the observed ones (m).
        simulations: the estimate's simulations.
    """

    values: dict[str, float]
    shots: int
    residual: float
    simulations: int


class _Unfit(Exception):
    """A simulation of the calibration did not complete (or had no derivative)."""


class CalibratingSolver(MultiShotSolver):
    """Calibrate the hidden parameters on the observed landings, then Newton on the calibrated
    model (the module docstring).

    Args:
        bounds: the prior box by :data:`PARAMETERS` name ((lo, hi), Pa, kg, m/s); default
            :func:`default_bounds` of the episode's nominal scene.
        observation_scale: ``s`` (m), the landing misfit counted as one prior half-width.
        prior_weight: ``lambda``, > 0.
        aim: the solver of the first shot on the nominal model (default
            :class:`~agents.classical.NewtonSolver` with exact derivatives); its pull angle is
            kept for every shot.
        max_fits: Gauss-Newton iterates per estimate.
        name: in reports.

    Attributes:
        calibrations: the estimates of the episode so far, one per shot after the first.
    """

    name = "calibrate"

    def __init__(
        self,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        *,
        observation_scale: float = 1e-3,
        prior_weight: float = 1.0,
        aim: NewtonSolver | None = None,
        max_fits: int = MAX_FITS,
        name: str | None = None,
    ) -> None:
        super().__init__()
        self.bounds = None if bounds is None else _checked_bounds(bounds)
        self.observation_scale = check_positive("observation_scale", observation_scale)
        self.prior_weight = check_positive("prior_weight", prior_weight)
        self.aim = aim or NewtonSolver("exact")
        self.max_fits = check_int_at_least("max_fits", max_fits, 1)
        self.name = name or self.name
        self.calibrations: list[Calibration] = []
        self._box: dict[str, tuple[float, float]] = {}
        self._target = np.zeros(1)

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> CalibratingSolver:
        """The solver with the priors of a multi-shot env (``YCatapultMultiShot-v0``, wrapped
        or not: its ``hidden_bounds()``, the ranges it draws from, not the draws); ``kwargs``
        as the constructor's."""
        box = env.unwrapped.hidden_bounds()
        names = {"wind_x": "tail_wind", "wind_y": "cross_wind"}
        return cls({name: box[names.get(name, name)] for name in PARAMETERS}, **kwargs)

    # ------------------------------------------------------------------ episode
    def _begin(self, target: np.ndarray) -> None:
        self._target = target.copy()
        self.calibrations = []
        self._box = dict(self.bounds or default_bounds(self._problem().scene.params))

    def _next_shot(self, history: ShotHistory) -> Mapping[str, float]:
        landed = history.landed
        if history.shots and history.shots[-1].landing is None and landed:
            # a failed shot teaches nothing: halfway back to the last that landed
            failed, good = history.shots[-1].action, landed[-1].action
            return {k: 0.5 * (failed[k] + good[k]) for k in good}
        if not landed:
            return self._aim(self._problem(), None)
        calibration = self.calibrate(history)
        self.calibrations.append(calibration)
        return self._aim(self.calibrated_problem(calibration.values), landed[-1].action)

    def _aim(self, problem: AimProblem, start: Mapping[str, float] | None) -> dict[str, float]:
        """The action ``problem``'s model aims at the target with, from ``start`` (its angle
        kept) or the aiming solver's own start; ``start`` again if the model finds none."""
        return self._model_action(self.aim, problem, self._target, start)

    # ------------------------------------------------------------------ calibration
    def calibrated_params(self, values: Mapping[str, float]) -> SceneParams:
        """The nominal scene's parameters with ``values`` (by :data:`PARAMETERS` name)."""
        nominal = self._problem().scene.params
        return nominal.with_values(
            string_youngs_modulus=values["string_youngs_modulus"],
            bird_mass=values["bird_mass"],
            wind=(values["wind_x"], values["wind_y"], 0.0),
        )

    def calibrated_problem(self, values: Mapping[str, float]) -> AimProblem:
        """The episode's aiming problem on the model with ``values``."""
        problem = self._problem()
        scene = type(problem.scene)(self.calibrated_params(values))
        return AimProblem(scene, problem.bounds, problem.reach, problem.hit_radius)

    def calibrate(self, history: ShotHistory) -> Calibration:
        """The regularised least-squares estimate on the landed shots of ``history``, started
        from the last estimate (or the prior's centre)."""
        shots = history.landed
        lo, hi = (np.array([self._box[n][i] for n in PARAMETERS]) for i in (0, 1))
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        free = half > 0.0  # a parameter known exactly (a zero-width range) is not fitted
        start = np.zeros(len(PARAMETERS))
        if self.calibrations:
            last = np.array([self.calibrations[-1].values[n] for n in PARAMETERS])
            start[free] = (last[free] - centre[free]) / half[free]
        rows = len(self._target)
        observed = np.concatenate([np.asarray(s.landing)[:rows] for s in shots])
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        simulations = 0

        def values_at(z_free: np.ndarray) -> np.ndarray:
            theta = centre.copy()
            theta[free] += half[free] * z_free
            return theta

        def evaluate(z_free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            nonlocal simulations
            key = z_free.tobytes()
            if key not in cache:
                theta = values_at(z_free)
                scene = type(self._problem().scene)(
                    self.calibrated_params(dict(zip(PARAMETERS, theta, strict=True)))
                )
                landings, jacobians = [], []
                for shot in shots:
                    simulations += 1
                    landing, jac = _landing_and_parameter_jacobian(scene, shot.action)
                    landings.append(landing[:rows])
                    jacobians.append(jac[:rows][:, free] * half[free])
                misfit = (np.concatenate(landings) - observed) / self.observation_scale
                prior = self.prior_weight * z_free
                jac = np.vstack(
                    [
                        np.vstack(jacobians) / self.observation_scale,
                        self.prior_weight * np.eye(free.sum()),
                    ]
                )
                cache[key] = (np.concatenate([misfit, prior]), jac)
            return cache[key]

        try:
            out = least_squares(
                lambda z: evaluate(z)[0],
                np.clip(start[free], -1.0, 1.0),
                jac=lambda z: evaluate(z)[1],
                bounds=(-1.0, 1.0),
                method="trf",
                xtol=1e-10,
                ftol=1e-12,
                gtol=1e-12,
                max_nfev=self.max_fits,
            )
            z_best, residuals = out.x, out.fun
        except _Unfit:
            if not cache:  # the start itself failed: stay there
                z_best, residuals = start[free], np.full(observed.size, np.nan)
            else:  # the best iterate that completed
                key = min(cache, key=lambda k: float(np.sum(cache[k][0] ** 2)))
                z_best, residuals = np.frombuffer(key), cache[key][0]
        self.charge(simulations)
        misfit = residuals[: observed.size] * self.observation_scale
        values = dict(zip(PARAMETERS, (float(v) for v in values_at(z_best)), strict=True))
        return Calibration(values, len(shots), float(np.sqrt(np.mean(misfit**2))), simulations)


def _landing_and_parameter_jacobian(scene, action: Mapping[str, float]):
    """The landing (x, y) of ``action`` on ``scene`` and its (2, 4) derivatives with respect to
    :data:`PARAMETERS`; :class:`_Unfit` if the launch fails or has no derivative there."""
    args = {"yaw": 0.0, **action}
    try:
        sens = launch_sensitivities(
            scene, args["pull"], args["angle"], args["yaw"], parameters=True
        )
    except (LaunchError, NotDifferentiableError) as exc:
        raise _Unfit(str(exc)) from exc
    if sens.parameters != PARAMETERS:
        raise ValueError(
            f"the calibration needs the sensitivities to {PARAMETERS} (a cable band), got "
            f"{sens.parameters}"
        )
    landing = np.array([sens.result.range, sens.result.lateral])
    return landing, sens.parameter_jacobian


def _checked_bounds(bounds: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    missing = set(PARAMETERS) - set(bounds)
    unknown = set(bounds) - set(PARAMETERS)
    if missing or unknown:
        raise ValueError(f"bounds must name exactly {PARAMETERS}, got {sorted(bounds)}")
    out = {}
    for name in PARAMETERS:
        lo, hi = (float(v) for v in bounds[name])
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(
                f"bounds[{name!r}] must be finite (lo, hi) with lo <= hi, got {lo, hi}"
            )
        if name in ("string_youngs_modulus", "bird_mass") and lo <= 0.0:
            raise ValueError(f"bounds[{name!r}] must be positive, got {lo, hi}")
        out[name] = (lo, hi)
    return out
