"""Time integration of the rod engine against vibration theory and exact conservation laws.

Every reference is independent of the engine's output: Euler-Bernoulli frequencies from
``references.py``, generalised eigenvalues of the engine's own Jacobian and lumped mass computed
here with scipy, the closed-form energy behaviour of each scheme on a linear mode, the exact
energy envelope of a mass-proportionally damped oscillator, free fall under constant gravity,
and a step's frames by their definitions (scipy's rotations).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from builders import STRIP, L, cantilever
from references import cantilever_frequencies
from scipy.spatial.transform import Rotation

from physics import (
    ConvergenceError,
    DynamicsResult,
    Event,
    Loads,
    Model,
    NewtonOptions,
    RodNetwork,
    integrate,
    solve_static,
)
from physics.dynamics import hermite_state
from physics.materials import SEED_STEEL
from physics.model import STANDARD_GRAVITY
from physics.newton import NewtonSystem, newton_solve

EI_SOFT = SEED_STEEL.youngs_modulus * STRIP.I1  # N m^2, bending along m1 (the thickness)
EI_STIFF = SEED_STEEL.youngs_modulus * STRIP.I2  # N m^2, bending along m2 (the width)
RHO_A = SEED_STEEL.density * STRIP.area  # kg/m
AMPLITUDE = 1e-5 * L  # m, tip amplitude of the linear-mode tests
# At dt ~ 1e-5 s the round-off of the inertia term c M (y - y_tilde) (c ~ 1/dt^2) exceeds the
# model's force_floor and Newton stalls just above its tolerance; a residual tolerance relative
# to the ~10 N elastic forces keeps the fine reference run converging (still ~1e-14 m per step).
REFERENCE_NEWTON = NewtonOptions(rtol=1e-5)


def rest_modes(model):
    """Generalised eigenpairs (omega in rad/s, full-length mode vectors) of K at rest vs M."""
    rest = model.rest_state()
    jac = model.new_jacobian()
    model.assemble(rest.q, rest, jacobian=jac)
    free = ~model.fixed
    stiffness = jac.to_dense()[np.ix_(free, free)]
    eigvals, vectors = scipy.linalg.eigh(stiffness, np.diag(model.mass[free]))
    modes = np.zeros((model.n_dofs, len(eigvals)))
    modes[free] = vectors
    return np.sqrt(eigvals), modes


def mode_state(model, rod, mode):
    """The rest state displaced along ``mode``, scaled to a tip lift of AMPLITUDE, at rest."""
    rest = model.rest_state()
    tip_z = model.node_dofs[rod.nodes[-1]][-1]
    state = rest.copy()
    state.q = rest.q + mode * (AMPLITUDE / mode[tip_z])
    frames = model.frames_at(state.q, rest)
    state.tangents = frames.tangents
    state.directors = frames.directors
    state.ref_twist = frames.ref_twist
    state.edge_angles = frames.edge_angles
    return state


def total_energy(result):
    """Stretch + bend + kinetic energy (J) of every stored state."""
    e = result.energies
    return e["stretch"] + e["bend"] + e["kinetic"]


@pytest.fixture(scope="module")
def planar_50():
    """The 50-node planar cantilever, its rest modes and the first-mode initial state."""
    model, rod = cantilever(50)
    omega, modes = rest_modes(model)
    return model, rod, omega, modes, mode_state(model, rod, modes[:, 0])


@pytest.fixture(scope="module")
def released_beam():
    """10-node cantilever pre-bent by a tip load P L^2 / EI = 0.5, released (no load, no gravity).

    With the load removed the tip node carries an unbalanced point force, which excites every
    bending mode with a tip participation whose phase error grows like k^2 for mode k; the
    classical orders only appear once dt resolves the top bending mode, so the mesh is kept
    coarse (top bending mode ~1650 rad/s at 10 nodes, ~7500 rad/s at 20).
    """
    model, rod = cantilever(10)
    omega, _ = rest_modes(model)
    tip = rod.nodes[-1]
    loads = Loads(forces={tip: np.array([0.0, -0.5 * EI_SOFT / L**2])})
    bent = solve_static(model, loads=loads, increments=5).state
    period = 2.0 * math.pi / omega[0]
    dt = period / 800.0
    t_end = 200 * dt  # a quarter period
    reference = integrate(
        model,
        bent,
        t_end,
        dt / 64,
        scheme="implicit_midpoint",
        record_energies=False,
        options=REFERENCE_NEWTON,
    )
    assert reference.n_rejected == 0
    return model, tip, bent, t_end, dt, reference


# ---------------------------------------------------------------------------------------------
# natural frequencies


def test_planar_frequencies_match_euler_bernoulli(planar_50) -> None:
    """First two eigenfrequencies of (K, M) at rest vs Euler-Bernoulli, within 1%."""
    _, _, omega, _, _ = planar_50
    reference = cantilever_frequencies(2, L, EI_SOFT, RHO_A)
    np.testing.assert_allclose(omega[:2], reference, rtol=0.01)


def test_3d_soft_plane_mode_matches_euler_bernoulli() -> None:
    """3-D strip with m1 along z: the lowest mode bends in x-z and matches EB with I1 (1%).

    The first mode polarised along y (bending across the width) matches EB with I2 too.
    """
    model, rod = cantilever(50, planar=False)
    omega, modes = rest_modes(model)
    nodes = list(rod.nodes)
    y_dofs, z_dofs = model.node_dofs[nodes, 1], model.node_dofs[nodes, 2]

    def share(k, dofs):
        return np.sum(model.mass[dofs] * modes[dofs, k] ** 2)  # modes are M-normalised

    assert share(0, z_dofs) > 0.99
    assert omega[0] == pytest.approx(cantilever_frequencies(1, L, EI_SOFT, RHO_A)[0], rel=0.01)
    first_y = next(k for k in range(len(omega)) if share(k, y_dofs) > 0.99)
    assert omega[first_y] == pytest.approx(
        cantilever_frequencies(1, L, EI_STIFF, RHO_A)[0], rel=0.01
    )


# ---------------------------------------------------------------------------------------------
# energy behaviour of the schemes on the first mode


@pytest.mark.parametrize("scheme", ["implicit_midpoint", "newmark"])
def test_second_order_schemes_conserve_energy(planar_50, scheme) -> None:
    """Undamped first mode, 20 periods at dt = T/100: energy within 0.1% of the initial one."""
    model, _, omega, _, start = planar_50
    period = 2.0 * math.pi / omega[0]
    out = integrate(model, start, 20 * period, period / 100, scheme=scheme)
    assert out.n_steps == 2000
    energy = total_energy(out)
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-3


@pytest.mark.parametrize("steps_per_period", [50, 20])
def test_implicit_euler_energy_decay(planar_50, steps_per_period) -> None:
    """Implicit Euler on the first mode: log(E_n / E_0) vs -n log(1 + (omega dt)^2), within 1%.

    omega is the discrete eigenfrequency of the mode; checked at every step of one period.
    """
    model, _, omega, _, start = planar_50
    period = 2.0 * math.pi / omega[0]
    dt = period / steps_per_period
    out = integrate(model, start, period, dt, scheme="implicit_euler")
    energy = total_energy(out)
    n = np.arange(len(energy))[1:]
    predicted = -n * math.log1p((omega[0] * dt) ** 2)
    np.testing.assert_allclose(np.log(energy[1:] / energy[0]), predicted, rtol=0.01)


def test_mass_proportional_damping_decay_rate() -> None:
    """Damped first mode (implicit midpoint, dt = T_d/100): energy decay rate vs gamma, 2%.

    For q'' + gamma q' + omega^2 q = 0 started from rest, the velocity vanishes again at every
    multiple of the damped period T_d = 2 pi / sqrt(omega^2 - gamma^2 / 4), where the energy is
    exactly E_0 exp(-gamma t).
    """
    gamma = 1.0  # 1/s
    model, rod = cantilever(50, damping=gamma)
    omega, modes = rest_modes(model)
    damped_period = 2.0 * math.pi / math.sqrt(omega[0] ** 2 - gamma**2 / 4)
    start = mode_state(model, rod, modes[:, 0])
    out = integrate(
        model, start, 5 * damped_period, damped_period / 100, scheme="implicit_midpoint"
    )
    energy = total_energy(out)
    at_periods = np.arange(100, len(energy), 100)
    rates = -np.log(energy[at_periods] / energy[0]) / out.t[at_periods]
    np.testing.assert_allclose(rates, gamma, rtol=0.02)


# ---------------------------------------------------------------------------------------------
# temporal convergence on a nonlinear release


def tip_errors(model, tip, result, reference):
    """Max over the run's stored times of |tip - reference tip| (m); dt_ref divides dt."""
    stride = round((len(reference.states) - 1) / (len(result.states) - 1))
    assert result.n_rejected == 0
    assert len(reference.states[::stride]) == len(result.states)
    tips = np.array([model.positions(s)[tip] for s in result.states])
    ref = np.array([model.positions(s)[tip] for s in reference.states[::stride]])
    return float(np.max(np.linalg.norm(tips - ref, axis=1)))


@pytest.mark.parametrize(
    ("scheme", "low", "high"),
    [("implicit_euler", 0.8, 1.2), ("implicit_midpoint", 1.8, 2.2), ("newmark", 1.8, 2.2)],
)
def test_temporal_convergence_order(released_beam, scheme, low, high) -> None:
    """Order from tip errors at dt, dt/2, dt/4 vs an implicit-midpoint run at dt/64.

    The error is the largest tip-position error over the stored times up to t_end (a quarter
    period), not only at t_end: the leading error coefficient is a sum of modal terms that
    oscillate in time, and at one instant it can nearly cancel (for implicit Euler it does at
    exactly T/4, where the first mode's amplitude error multiplies cos(omega t) = 0).
    """
    model, tip, bent, t_end, dt, reference = released_beam
    errors = [
        tip_errors(
            model,
            tip,
            integrate(model, bent, t_end, dt / 2**k, scheme=scheme, record_energies=False),
            reference,
        )
        for k in range(3)
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders >= low) & (orders <= high)), (errors, orders)


# ---------------------------------------------------------------------------------------------
# events


def tip_vz(model, rod):
    """Event function: vertical velocity (m/s) of the rod's tip."""
    dof = model.node_dofs[rod.nodes[-1]][-1]
    return lambda state: float(state.v[dof])


def test_terminal_event_at_half_period(planar_50) -> None:
    """From rest at max lift the tip velocity first rises through zero at T/2 (0.5%).

    T = 2 pi / omega of the discrete mode; implicit midpoint at dt = T/200. The terminal event
    stops the run: status 1, the last stored time and state are the interpolated event's.
    """
    model, rod, omega, _, start = planar_50
    period = 2.0 * math.pi / omega[0]
    dt = period / 200
    event = Event(tip_vz(model, rod), terminal=True, direction=1.0, name="tip at rest")
    out = integrate(model, start, period, dt, scheme="implicit_midpoint", events=[event])
    assert out.status == 1
    assert len(out.t_events[0]) == 1
    t_event = out.t_events[0][0]
    assert t_event == pytest.approx(period / 2, rel=0.005)
    assert out.t[-1] == t_event
    assert out.t[-2] < t_event < out.t[-2] + dt  # interpolated inside a step, not a step end
    last, hit = out.states[-1], out.state_events[0][0]
    assert last.time == t_event
    np.testing.assert_array_equal(last.q, hit.q)
    np.testing.assert_array_equal(last.v, hit.v)
    assert abs(event.function(last)) < 1e-8 * omega[0] * AMPLITUDE


def test_non_terminal_event_records_every_crossing(planar_50) -> None:
    """direction=0 over three periods: six zero crossings of the tip velocity, at k T/2 (0.5%).

    The run goes to 3.25 T so that the crossing at 3 T lies inside a step.
    """
    model, rod, omega, _, start = planar_50
    period = 2.0 * math.pi / omega[0]
    event = Event(tip_vz(model, rod), terminal=False, direction=0.0)
    out = integrate(
        model, start, 3.25 * period, period / 200, scheme="implicit_midpoint", events=[event]
    )
    assert out.status == 0
    assert out.t[-1] == pytest.approx(3.25 * period)
    np.testing.assert_allclose(
        out.t_events[0], np.arange(1, 7) * period / 2, rtol=0, atol=0.005 * period / 2
    )
    assert len(out.state_events[0]) == 6


# ---------------------------------------------------------------------------------------------
# failure handling and input validation


@pytest.mark.parametrize(
    ("scheme", "dt"),
    [
        ("implicit_euler", 1.0),
        ("implicit_euler", 10.0),
        ("implicit_midpoint", 1.0),
        ("newmark", 1.0),
        ("newmark", 10.0),
    ],
)
def test_huge_step_converges_or_raises_without_nan(scheme, dt) -> None:
    """A strongly bent 20-node beam released with dt >> T: converge, or ConvergenceError.

    Either way no stored state holds a NaN; the error carries step, time, residual and the
    partial DynamicsResult up to the failing step.
    """
    model, rod = cantilever(20)
    loads = Loads(forces={rod.nodes[-1]: np.array([0.0, -2.0 * EI_SOFT / L**2])})
    bent = solve_static(model, loads=loads, increments=15).state
    t_end = 3 * dt
    try:
        result = integrate(model, bent, t_end, dt, scheme=scheme)
    except ConvergenceError as err:
        result = err.partial
        assert isinstance(result, DynamicsResult)
        assert isinstance(err.step, int) and err.step == result.n_steps
        assert 0.0 <= err.time < t_end and err.time == pytest.approx(result.t[-1])
        assert math.isfinite(err.residual) and err.residual > 0.0
    assert len(result.states) == len(result.t) >= 1
    for state in result.states:
        assert np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.v))


@pytest.mark.parametrize(
    ("t_end", "dt", "field"),
    [
        (1.0, 0.0, "dt"),
        (1.0, -1e-3, "dt"),
        (1.0, math.nan, "dt"),
        (0.0, 1e-3, "t_end"),
        (-1.0, 1e-3, "t_end"),
        (math.nan, 1e-3, "t_end"),
    ],
)
def test_bad_time_arguments_raise_value_error(t_end, dt, field) -> None:
    """dt <= 0 (or NaN) and t_end <= start time raise a ValueError naming the field."""
    model, _ = cantilever(5)
    with pytest.raises(ValueError, match=field):
        integrate(model, model.rest_state(), t_end, dt)


# ---------------------------------------------------------------------------------------------
# free fall


@pytest.mark.parametrize("planar", [True, False])
def test_free_rod_falls_as_g_t_squared_over_two(planar) -> None:
    """Free inclined rod under gravity: centre-of-mass drop vs g t^2 / 2 at every step (1e-9).

    Implicit midpoint is exact for a constant force; the lumped masses are half an edge at the
    ends and a full edge inside (equal edges), which the centre of mass is weighted with.
    """
    g = 9.80665
    n = 6
    net = RodNetwork(planar=planar)
    start, end = ([0.0, 0.5], [0.2, 0.6]) if planar else ([0.0, 0.0, 0.5], [0.2, 0.1, 0.6])
    net.add_rod(section=STRIP, material=SEED_STEEL, start=start, end=end, n_nodes=n)
    model = Model(net, gravity=g)
    weights = np.r_[0.5, np.ones(n - 2), 0.5]
    weights /= weights.sum()
    out = integrate(model, model.rest_state(), 0.1, 1e-3, scheme="implicit_midpoint")
    com = np.array([weights @ model.positions(s) for s in out.states])
    drop = com[0, 2] - com[1:, 2]
    exact = 0.5 * g * out.t[1:] ** 2
    np.testing.assert_allclose(drop, exact, rtol=1e-9, atol=0)
    np.testing.assert_allclose(com[:, :2] - com[0, :2], 0.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("planar", [True, False])
def test_implicit_euler_guess_holds_the_acceleration(planar) -> None:
    """Free fall under implicit Euler: each step's guess ``q + dt v + dt^2 a`` is the step's
    solution (``q1 = q0 + dt v0 + dt^2 g`` for a constant force), so no step needs a Newton
    iteration and the drop is the scheme's exact ``g dt^2 k (k + 1) / 2`` after ``k`` steps."""
    g, dt = 9.80665, 1e-3
    net = RodNetwork(planar=planar)
    start, end = ([0.0, 0.5], [0.2, 0.6]) if planar else ([0.0, 0.0, 0.5], [0.2, 0.1, 0.6])
    net.add_rod(section=STRIP, material=SEED_STEEL, start=start, end=end, n_nodes=6)
    model = Model(net, gravity=g)
    out = integrate(model, model.rest_state(), 20 * dt, dt, scheme="implicit_euler")
    assert out.n_steps == 20 and out.n_newton == 0
    k = np.arange(len(out.states))
    drop = out.states[0].q[model.node_dofs[:, -1]][None] - np.array(
        [s.q[model.node_dofs[:, -1]] for s in out.states]
    )
    exact = np.outer(0.5 * g * dt**2 * k * (k + 1), np.ones(drop.shape[1]))
    np.testing.assert_allclose(drop, exact, rtol=1e-9)


@pytest.mark.parametrize(
    ("scheme", "h", "k"),
    [("implicit_euler", 1.0, 1.0), ("implicit_midpoint", 0.5, 0.25), ("newmark", 1.0, 0.5)],
)
def test_guesses_hold_the_acceleration_and_fall_back_to_constant_velocity(scheme, h, k) -> None:
    """A step's guess is ``q + h v + k a`` and its fallback ``q + h v`` on the free DOFs, ``q``
    on the fixed ones: ``h, k = dt, dt^2`` for implicit Euler, ``dt / 2, dt^2 / 4`` for the
    midpoint rule's half step, ``dt, dt^2 / 2`` for Newmark (``a1 = a0``)."""
    from physics.dynamics import STEPPERS

    model, _ = cantilever(6, gravity=STANDARD_GRAVITY)
    state = model.rest_state()
    rng = np.random.default_rng(5)
    state.v, state.a = rng.standard_normal(model.n_dofs), rng.standard_normal(model.n_dofs)
    stepper, dt = STEPPERS[scheme](model), 2e-3
    free = ~model.fixed
    guess = stepper.guess(state, dt)
    fallback = stepper.guess(state, dt, accelerate=False)
    velocity = state.q + h * dt * state.v
    np.testing.assert_allclose(guess[free], (velocity + k * dt**2 * state.a)[free])
    np.testing.assert_allclose(fallback[free], velocity[free])
    np.testing.assert_array_equal(guess[~free], state.q[~free])
    np.testing.assert_array_equal(fallback[~free], state.q[~free])


def test_implicit_euler_redoes_a_failed_solve_from_the_constant_velocity_guess(
    monkeypatch,
) -> None:
    """A release at 40 times the realistic Y's step: the band snaps within one step, the
    last step's acceleration makes a guess from which Newton diverges, and the solve is redone
    from the constant-velocity guess instead of cutting the step; the launch is the one that
    guesses with constant velocity throughout (the same steps, the same landing)."""
    from physics.dynamics import ImplicitEuler
    from physics.scenes.ycatapult import PAPER_ACTION, PRESETS, YCatapult

    params = PRESETS["realistic"].with_values(string_model="rod", scheme="implicit_euler",
                                              dt=0.02)  # fmt: skip
    first = YCatapult(params).launch(0.3, PAPER_ACTION["angle"], 0.0)
    monkeypatch.setattr(ImplicitEuler, "accelerate", False)
    constant = YCatapult(params).launch(0.3, PAPER_ACTION["angle"], 0.0)
    assert first.status == constant.status == "ok"
    assert first.solver["rejected_steps"] == constant.solver["rejected_steps"] == 0
    assert first.solver["steps"] == constant.solver["steps"]
    assert first.solver["newton_iterations"] > constant.solver["newton_iterations"]  # the retry
    assert abs(first.range - constant.range) < 1e-9


def _count_calls(monkeypatch) -> list[int]:
    """Count the compiled calls of time steps (``TimeStepper.march``) and their steps."""
    from physics.dynamics import TimeStepper

    calls: list[int] = []
    march = TimeStepper.march

    def counted(self, state, dt, n_steps, *args, **kwargs):
        calls.append(n_steps)
        return march(self, state, dt, n_steps, *args, **kwargs)

    monkeypatch.setattr(TimeStepper, "march", counted)
    return calls


@pytest.mark.parametrize("scene", ["beam", "y_realistic"])
def test_steps_taken_many_a_call_are_the_steps_taken_one_a_call(monkeypatch, scene) -> None:
    """``integrate`` takes up to ``MAX_BATCH`` steps in one compiled call, evaluates the events
    after it and drops the steps past a terminal crossing: a launch (a hand letting go, a
    terminal event on elastic forces; planar and 3-D) is the one it is with one step a call,
    to the bit, in fewer calls."""
    import physics.dynamics
    from physics.scenes.beam import PRESETS as BEAM_PRESETS
    from physics.scenes.beam import BeamCatapult
    from physics.scenes.ycatapult import PRESETS, YCatapult

    def launch():
        if scene == "beam":
            return BeamCatapult(BEAM_PRESETS["default"]).launch(0.2, math.radians(20.0))
        return YCatapult(PRESETS["realistic"]).launch(0.3, math.radians(45.0), math.radians(5.0))

    calls = _count_calls(monkeypatch)
    many = launch()
    many_calls = list(calls)
    monkeypatch.setattr(physics.dynamics, "MAX_BATCH", 1)
    calls.clear()
    one = launch()
    assert one.status == many.status == "ok"
    assert max(many_calls) > 1 and set(calls) == {1}
    assert len(many_calls) < len(calls) / 2
    assert (many.range, many.lateral, many.release_time) == (
        one.range,
        one.lateral,
        one.release_time,
    )
    assert many.solver == one.solver


@pytest.mark.parametrize("planar", [True, False])
def test_an_event_on_the_forces_at_some_dofs_sees_them_as_on_every_dof(planar) -> None:
    """A cantilever falls from rest under gravity until the elastic force on its tip rises
    through the tip's weight: with ``force_dofs`` the steps sum only the terms at the tip, and
    the run (crossing, states, Newton counts) is the one with every DOF's forces, to the bit.
    An event that reads forces outside its ``force_dofs`` raises, instead of never firing."""
    model, rod = cantilever(20, planar=planar, gravity=STANDARD_GRAVITY)
    tip = model.node_dofs[rod.nodes[-1]]
    weight = model.node_mass[rod.nodes[-1]] * STANDARD_GRAVITY

    def run(function, force_dofs):
        event = Event(function, terminal=True, direction=1.0, forces=True, force_dofs=force_dofs)
        return integrate(model, model.rest_state(), 0.5, 1e-3, scheme="implicit_midpoint",
                         events=[event], record_energies=False)  # fmt: skip

    def tip_force(state, force):
        return float(force[tip[-1]]) - weight

    every, some = run(tip_force, None), run(tip_force, tuple(tip.tolist()))
    assert every.status == some.status == 1
    assert 0.0 < every.t_events[0][0] == some.t_events[0][0] < 0.5
    assert (every.n_steps, every.n_newton) == (some.n_steps, some.n_newton)
    for a, b in zip(every.states, some.states, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.v, b.v)
    middle = model.node_dofs[rod.nodes[10]]
    with pytest.raises(ValueError, match="force_dofs"):
        run(lambda state, force: float(force[middle[-1]]) - weight, tuple(tip.tolist()))


def test_bad_force_dofs_raise_value_error_naming_them() -> None:
    """``force_dofs`` without ``forces``, or naming a DOF the model does not have, is refused
    with the field named (not an IndexError inside a step)."""
    model, _ = cantilever(5, gravity=STANDARD_GRAVITY)
    with pytest.raises(ValueError, match="force_dofs needs forces=True"):
        Event(lambda state: 1.0, force_dofs=(0,))
    event = Event(lambda state, force: 1.0, forces=True, force_dofs=(0, model.n_dofs))
    with pytest.raises(
        ValueError, match=rf"force_dofs must be DOF indices in \[0, {model.n_dofs - 1}\]"
    ):
        integrate(model, model.rest_state(), 0.01, 1e-3, events=[event], record_energies=False)


def test_a_stepper_steps_as_a_fresh_one_when_its_end_moments_change() -> None:
    """A stepper keeps Newton's arguments from call to call: after calls under no end moment,
    a step under one is that of a fresh stepper, to the bit (and differs from a step without
    it)."""
    from physics.dynamics import ImplicitMidpoint

    model, _ = cantilever(10, gravity=STANDARD_GRAVITY)
    state, dead = model.rest_state(), model.gravity_vector[None]
    kept = ImplicitMidpoint(model)
    for _ in range(3):
        state = kept.march(state, 1e-3, 2, dead, {}).states[-1]
    moment = {model.n_real_edges - 1: 0.5}
    turned = kept.march(state, 1e-3, 1, dead, moment).states[0].q
    np.testing.assert_array_equal(
        turned, ImplicitMidpoint(model).march(state, 1e-3, 1, dead, moment).states[0].q
    )
    assert not np.array_equal(
        turned, ImplicitMidpoint(model).march(state, 1e-3, 1, dead, {}).states[0].q
    )


@pytest.mark.parametrize("planar", [True, False])
def test_a_call_assembles_each_steps_jacobian_at_its_solution(planar) -> None:
    """``march(..., jacobians=True)`` assembles each step's Jacobian in its compiled call: for
    every step it is the model's assembly of that step's system at its solution, to the bit
    (midpoint rule: the solution is the step's midpoint, its frames transported from the step's
    start; planar: under an end moment too), and the steps are those taken without it."""
    from physics.dynamics import ImplicitMidpoint

    model, _ = cantilever(10, planar=planar, gravity=STANDARD_GRAVITY)
    moments = {model.n_real_edges - 1: 0.05} if planar else {}
    state, dead = model.rest_state(), model.gravity_vector[None]
    stepper = ImplicitMidpoint(model)
    marched = stepper.march(state, 2e-3, 4, dead, moments, jacobians=True)
    plain = ImplicitMidpoint(model).march(state, 2e-3, 4, dead, moments)
    assert len(marched.states) == 4
    for i, (a, b) in enumerate(zip(marched.states, plain.states, strict=True)):
        np.testing.assert_array_equal(a.q, b.q)
        system, y = marched.solve(i)
        jacobian = model.new_jacobian()
        model.assemble(y, system.source, mass_coefficient=system.mass_coefficient,
                       y_tilde=system.y_tilde, dead_load=system.dead_load,
                       end_moments=system.end_moments, jacobian=jacobian)  # fmt: skip
        stepper._last_solve = (marched, i)
        np.testing.assert_array_equal(stepper.linear_band(), jacobian.ab)
        assert np.abs(jacobian.ab).max() > 0.0
    assert not np.array_equal(marched._jacobians[0], marched._jacobians[3])


def test_a_step_that_fails_within_a_call_is_cut_as_it_is_alone(monkeypatch) -> None:
    """A tip force of 1 MN switched on after 0.1 s of rest makes the step at its switch fail
    (and one of its halves) in the middle of a compiled call of 16 steps: the steps before it
    stand, the step is cut, and every state, Newton count and work count is that of one step
    a call."""
    import physics.dynamics

    model, rod = cantilever(20)
    loads = Loads(forces={rod.nodes[-1]: np.array([0.0, -1e6])})

    def run():
        return integrate(model, model.rest_state(), 0.3, 0.01, loads=loads, record_energies=False,
                         load_scale=lambda t: 0.0 if t < 0.1 else 1.0)  # fmt: skip

    calls = _count_calls(monkeypatch)
    many = run()
    assert calls[0] == 16 and many.n_rejected >= 1
    monkeypatch.setattr(physics.dynamics, "MAX_BATCH", 1)
    one = run()
    assert (many.n_steps, many.n_rejected, many.n_newton) == (
        one.n_steps,
        one.n_rejected,
        one.n_newton,
    )
    np.testing.assert_array_equal(many.extras["newton_work"], one.extras["newton_work"])
    np.testing.assert_array_equal(many.t, one.t)
    for a, b in zip(many.states, one.states, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.v, b.v)


def _minimal_rotation(a: np.ndarray, b: np.ndarray) -> Rotation:
    """The rotation about ``a x b`` that takes the unit vector ``a`` to ``b`` (scipy)."""
    axis = np.cross(a, b)
    sine = np.linalg.norm(axis)
    if sine == 0.0:
        return Rotation.identity()
    return Rotation.from_rotvec(axis / sine * math.atan2(sine, float(a @ b)))


def _reference_frames(model, q, source):
    """Tangents, time-parallel directors, reference twists and unwrapped edge angles at ``q``
    from ``source``, by their definitions: unit edge vectors; each source director turned by
    the minimal rotation of its source tangent onto the new one; at each stencil, the first
    edge's director turned onto the second tangent and by the source twist, then the signed
    angle to the second director about that tangent; each edge's turn in the plane added to
    its source angle."""
    x = q[model.node_dofs]
    e = x[model.edge_nodes[:, 1]] - x[model.edge_nodes[:, 0]]
    t = e / np.linalg.norm(e, axis=1)[:, None]
    if model.planar:
        ts = source.tangents
        turn = np.arctan2(ts[:, 0] * t[:, 1] - ts[:, 1] * t[:, 0], np.sum(ts * t, axis=1))
        return t, None, None, source.edge_angles + turn
    pairs = zip(source.tangents, t, source.directors, strict=True)
    u = np.array([_minimal_rotation(t0, t1).apply(d) for t0, t1, d in pairs])
    twist = np.empty(model.n_stencils)
    for k, ((ea, eb), (sa, sb)) in enumerate(zip(model.st_edges, model.st_signs, strict=True)):
        a, b = sa * t[ea], sb * t[eb]
        p = _minimal_rotation(a, b).apply(u[ea])
        p = Rotation.from_rotvec(b * source.ref_twist[k]).apply(p)
        twist[k] = source.ref_twist[k] + math.atan2(float(np.cross(p, u[eb]) @ b), float(p @ u[eb]))
    return t, u, twist, None


@pytest.mark.parametrize("scheme", ["implicit_euler", "implicit_midpoint"])
@pytest.mark.parametrize("planar", [True, False])
def test_step_and_static_frames_follow_their_definitions(planar, scheme) -> None:
    """The frames a time step and a static solve return (computed in their compiled call)
    are those their definitions give at the new coordinates from the step's source, computed
    here with numpy and scipy's rotations (1e-12)."""
    model, rod = cantilever(8, planar=planar, gravity=STANDARD_GRAVITY)
    rest = model.rest_state()
    down, across = np.zeros(model.dim), np.zeros(model.dim)
    down[-1], across[0 if planar else 1] = -20.0, 20.0  # across: along y (3-D), x (planar)
    # the tip pushed down and the middle sideways: a non-planar curve, with reference twist
    loads = Loads(forces={rod.nodes[-1]: down, rod.nodes[4]: across})
    out = integrate(model, rest, 5e-3, 1e-3, scheme=scheme, loads=loads, record_energies=False)
    heavy = model.dead_load_vector(loads.scaled(10.0))  # a large static deflection
    static = newton_solve(model, NewtonSystem(rest, dead_load=heavy), rest.q,
                          model.new_jacobian())  # fmt: skip
    assert static.converged
    pairs = [(a, b.q, b) for a, b in zip(out.states, out.states[1:], strict=False)]
    names = ("tangents", "directors", "ref_twist", "edge_angles")
    for source, q, got in pairs + [(rest, static.y, static.frames)]:
        for name, want in zip(names, _reference_frames(model, q, source), strict=True):
            if want is not None:
                np.testing.assert_allclose(getattr(got, name), want, rtol=0, atol=1e-12,
                                           err_msg=name)  # fmt: skip
    assert np.ptp(out.final.tangents[:, -1]) > 1e-3  # the loads bent the rod
    if not planar:
        assert np.ptp(static.frames.ref_twist) > 1e-3  # out of its plane: reference twist


# ---------------------------------------------------------------------------------------------
# pieces of a step


def test_hermite_state_reproduces_a_cubic_in_time() -> None:
    """The interpolant of a step is exact for coordinates cubic in time: its value, rate and
    acceleration match the cubic's at an interior time."""
    model, _ = cantilever(6)
    rest = model.rest_state()
    rng = np.random.default_rng(3)
    coefficients = 1e-3 * rng.standard_normal((4, model.n_dofs))  # q(t) = sum c_k t^k

    def cubic(t: float, derivative: int) -> np.ndarray:
        powers = [[1, t, t**2, t**3], [0, 1, 2 * t, 3 * t**2], [0, 0, 2, 6 * t]][derivative]
        return rest.q * (derivative == 0) + np.asarray(powers) @ coefficients

    def state_at(t: float):
        state = rest.copy()
        state.time, state.q, state.v = t, cubic(t, 0), cubic(t, 1)
        return state

    t0, t1, t = 0.2, 0.25, 0.2317
    mid = hermite_state(model, state_at(t0), state_at(t1), t)
    assert mid.time == t
    for derivative, got in enumerate((mid.q, mid.v, mid.a)):
        np.testing.assert_allclose(got, cubic(t, derivative), rtol=1e-9, atol=1e-12)


def test_newton_arguments_follow_the_model_solved() -> None:
    """One matrix serves solves of models with other constraints: each solve matches the same
    solve on a fresh matrix (the arguments kept on the matrix are those of the model solved)."""
    model, rod = cantilever(8, gravity=STANDARD_GRAVITY)
    rest = model.rest_state()
    held_state = rest.copy()
    held = model.holding(held_state, rod.nodes[-1], [L, -0.01])
    shared = model.new_jacobian()
    for m, state in ((model, rest), (held, held_state), (model, rest)):
        on_shared = newton_solve(m, NewtonSystem(state), state.q, shared)
        on_fresh = newton_solve(m, NewtonSystem(state), state.q, m.new_jacobian())
        assert on_shared.converged and on_fresh.converged
        np.testing.assert_array_equal(on_shared.y, on_fresh.y)
    tip_z = model.node_dofs[rod.nodes[-1]][-1]
    assert on_shared.y[tip_z] < -1e-6  # the free tip sags under gravity: not the held solve's
