"""Forward sensitivities (physics.sensitivity, physics.scenes.sensitivity) against central
finite differences.

Every piece is checked against differences of the function it linearises: the holonomy of
parallel transport (the frames' local geometry), the completed step Jacobian (the residual), the
hold (the static solve), one step of each scheme (the stepper, with the hidden reference frames
perturbed consistently), the flight (physics.flight.fly), and the whole launch (the scene) with
its release time. Finite differences of solver output use tight Newton tolerances (see the
module docstring of physics.scenes.sensitivity).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from physics.banded import BandMatrix
from physics.dynamics import accelerations, integrate, make_stepper
from physics.flight import Drag, fly
from physics.frames import parallel_transport
from physics.launch import LaunchError, NotDifferentiableError
from physics.newton import NewtonOptions
from physics.scenes.beam import BeamCatapult, BeamParams
from physics.scenes.sensitivity import (
    landing_jacobian,
    launch_jacobian,
    launch_jacobian_fd,
    launch_sensitivities,
    relative_difference,
)
from physics.scenes.ycatapult import PRESETS, YCatapult
from physics.sensitivity import (
    StepSensitivity,
    band_matmul,
    edge_tangents,
    hold_sensitivity,
    modulus_derivative,
    transport_holonomy,
)
from physics.state import RodState

TIGHT = {"newton_rtol": 1e-11, "newton_xtol": 1e-13}
REALISTIC = PRESETS["realistic"].with_values(**TIGHT)
# The paper preset's string bends and twists: the hidden frame terms act on it.
PAPER = PRESETS["paper"].with_values(stem_nodes=5, arm_nodes=5, string_nodes=11)
ACTION = np.array([0.25, math.radians(35.0), math.radians(10.0)])
STEP_OPTIONS = NewtonOptions(rtol=1e-13, xtol=1e-12, max_iter=50)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def test_transport_holonomy_matches_parallel_transport():
    """The first-order rotation between the two transport paths, against the transports."""
    rng = np.random.default_rng(1)
    t0, t1 = unit(rng.normal(size=3)), unit(rng.normal(size=3))
    u0 = unit(np.cross(t0, rng.normal(size=3)))
    d0, d1 = rng.normal(size=3), rng.normal(size=3)
    d0 -= (d0 @ t0) * t0
    d1 -= (d1 @ t1) * t1

    def angle(eps: float) -> float:
        a, b = unit(t0 + eps * d0), unit(t1 + eps * d1)
        w = parallel_transport(parallel_transport(u0, t0, a), a, b)
        ref = parallel_transport(parallel_transport(u0, t0, t1), t1, b)
        return math.atan2(np.cross(ref, w) @ b, ref @ w)

    h = 1e-6
    fd = (angle(h) - angle(-h)) / (2 * h)
    exact = transport_holonomy(t0[None], t1[None], d0[None, :, None], d1[None, :, None])
    assert abs(fd) > 1e-2
    assert exact[0, 0] == pytest.approx(fd, rel=1e-7)


@pytest.fixture(scope="module")
def moving():
    """The coarse paper catapult 30 ms after the release: bent, twisted and moving."""
    scene = YCatapult(PAPER)
    model, rig, held = scene.hold(*ACTION)
    model = model.released(rig.pouch)
    out = integrate(
        model,
        held.state,
        0.03,
        PAPER.dt,
        scheme=PAPER.scheme,
        options=STEP_OPTIONS,
        record_energies=False,
    )
    state = out.final
    state.a = accelerations(model, state, model.gravity_vector, {})
    return model, state


def test_jacobian_away_from_its_source_matches_residual(moving):
    """Away from the configuration its frames are transported from, the assembled Jacobian
    (with the transport's holonomy) is the derivative of the residual; the holonomy matters."""
    model, source = moving
    rng = np.random.default_rng(2)
    y = source.q + 0.05 * np.where(model.fixed, 0.0, rng.normal(size=model.n_dofs))
    jac = model.new_jacobian()
    model.assemble(y, source, jacobian=jac)
    d = np.where(model.fixed, 0.0, rng.normal(size=model.n_dofs))
    h = 1e-6
    fd = model.assemble(y + h * d, source).residual - model.assemble(y - h * d, source).residual
    fd /= 2 * h
    scale = np.abs(fd).max()
    assert np.abs(jac.to_dense() @ d - fd).max() < 1e-6 * scale
    # assembled with the same frames taken as their own source, it lacks the holonomy
    frames = model.frames_at(y, source)
    at_y = RodState(
        source.time,
        y,
        source.v,
        frames.tangents,
        frames.directors,
        frames.ref_twist,
        frames.edge_angles,
    )
    plain = model.new_jacobian()
    model.assemble(y, at_y, jacobian=plain)
    assert np.abs(plain.to_dense() @ d - fd).max() > 1e-5 * scale


def test_hold_sensitivity_matches_fd():
    """Held positions against differences of the static solve, for the hand's target moved
    as the three action components move it (differences of ``pull_target``)."""
    scene = YCatapult(PAPER.with_values(**TIGHT))
    model, rig, held = scene.hold(*ACTION)
    model = model.released(rig.pouch)
    h = 1e-5
    steps = np.eye(3) * h
    d_target = np.column_stack(
        [
            (scene.pull_target(*(ACTION + e)) - scene.pull_target(*(ACTION - e))) / (2 * h)
            for e in steps
        ]
    )
    dq, _ = hold_sensitivity(model, held.state, rig.pouch, d_target)
    for j, e in enumerate(steps):
        hi = scene.hold(*(ACTION + e))[2].state.q[model.node_dofs]
        lo = scene.hold(*(ACTION - e))[2].state.q[model.node_dofs]
        fd = (hi - lo) / (2 * h)
        assert np.abs(dq[model.node_dofs][:, :, j] - fd).max() < 1e-6 * np.abs(fd).max()


def canonical_twist(model, state: RodState, reference: RodState) -> np.ndarray:
    """``state.q`` with its twist angles measured from ``reference``'s directors spatially
    transported onto ``state``'s tangents (the gauge of the sensitivities)."""
    q = state.q.copy()
    for e in range(model.n_edges):
        t = state.tangents[e]
        w = parallel_transport(reference.directors[e], reference.tangents[e], t)
        w = unit(w - (w @ t) * t)
        u = state.directors[e]
        q[model.edge_dofs[e]] += math.atan2(np.cross(w, u) @ t, w @ u)
    return q


@pytest.mark.parametrize("damping", [0.0, 20.0])
@pytest.mark.parametrize("scheme", ["implicit_midpoint", "implicit_euler", "newmark"])
def test_step_map_matches_fd(moving, scheme, damping):
    """One step from a perturbed state (positions, twist, rates, accelerations; its reference
    frames transported onto the perturbed tangents) against the linearised step, with and
    without mass-proportional damping (1/s)."""
    model, s0 = moving
    model = copy.copy(model)
    model.damping = damping
    rng = np.random.default_rng(3)
    dq, dv, da = (
        np.where(model.fixed, 0.0, rng.normal(size=model.n_dofs))[:, None] * s
        for s in (1.0, 10.0, 100.0)
    )
    stepper = make_stepper(model, scheme, STEP_OPTIONS)
    dead, dt = model.gravity_vector, PAPER.dt
    tracker = StepSensitivity(model, dq, dv, da)
    new, _ = stepper.step(s0, dt, dead, {})
    tracker(stepper, s0, new, dt)

    def step(eps: float) -> tuple[np.ndarray, np.ndarray]:
        q = s0.q + eps * dq[:, 0]
        frames = model.frames_at(q, s0)
        start = RodState(
            s0.time,
            q,
            s0.v + eps * dv[:, 0],
            frames.tangents,
            frames.directors,
            frames.ref_twist,
            frames.edge_angles,
            s0.a + eps * da[:, 0],
        )
        end, _ = stepper.step(start, dt, dead, {})
        return canonical_twist(model, end, new), end.v

    h = 1e-6
    (qp, vp), (qm, vm) = step(h), step(-h)
    fd_q, fd_v = (qp - qm) / (2 * h), (vp - vm) / (2 * h)
    for exact, fd in ((tracker.dq[:, 0], fd_q), (tracker.dv[:, 0], fd_v)):
        for dofs in (model.node_dofs.ravel(), model.edge_dofs):
            assert np.abs(exact[dofs] - fd[dofs]).max() < 1e-6 * np.abs(fd[dofs]).max()


@pytest.mark.parametrize("drag", [False, True])
def test_flight_jacobian_matches_fd(drag):
    params = PRESETS["realistic"].with_values(drag=drag)
    pos, vel = np.array([-0.2, 0.05, 0.8]), np.array([15.0, 2.0, 12.0])
    rng = np.random.default_rng(4)
    d_pos, d_vel = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))

    class Release:
        release_position, release_velocity = pos.tolist(), vel.tolist()

    exact = landing_jacobian(params, Release, d_pos, d_vel)
    air = Drag(params.drag_coefficient, params.bird_diameter, params.air_density) if drag else None

    def land(eps: float, j: int) -> np.ndarray:
        flight = fly(
            pos + eps * d_pos[:, j],
            vel + eps * d_vel[:, j],
            mass=params.bird_mass,
            drag=air,
            gravity=params.gravity,
        )
        return flight.landing_point[:2]

    h = 1e-5
    fd = np.column_stack([(land(h, j) - land(-h, j)) / (2 * h) for j in range(2)])
    assert relative_difference(fd, exact) < 1e-6


@pytest.mark.parametrize("action", [(0.3, math.radians(45.0), 0.0), tuple(ACTION)])
def test_launch_jacobian_matches_fd(action):
    """The realistic preset (cable band, drag), yawed and not: within 1e-4 relative."""
    scene = YCatapult(REALISTIC)
    result, jac = launch_jacobian(scene, *action)
    assert result.to_dict() | {"wall_time": 0} == scene.launch(*action).to_dict() | {"wall_time": 0}
    fd_result, fd = launch_jacobian_fd(scene, *action)
    assert fd_result.range == result.range
    assert relative_difference(jac, fd) < 1e-4
    assert abs(jac[0, 0]) > 10.0 and abs(jac[1, 2]) > 1.0  # range grows with the pull...


def test_launch_jacobian_matches_fd_with_twisting_string():
    """The coarse paper preset: a bending, twisting string carries the hidden frame terms."""
    scene = YCatapult(PAPER.with_values(**TIGHT))
    _, jac = launch_jacobian(scene, *ACTION)
    _, fd = launch_jacobian_fd(scene, *ACTION)
    assert relative_difference(jac, fd) < 1e-5


def test_jacobian_is_of_the_refined_run():
    """A step too long for the energy balance is refined by the scene; the Jacobian is that of
    the returned (refined) run, so it matches differences of the refined launches."""
    scene = YCatapult(REALISTIC.with_values(dt=8e-3))
    result, jac = launch_jacobian(scene, *ACTION)
    assert result.solver["dt"] == pytest.approx(2e-3)
    _, fd = launch_jacobian_fd(scene, *ACTION)
    assert relative_difference(jac, fd) < 1e-4


@pytest.mark.parametrize(
    ("params", "action"),
    [
        (BeamParams(**TIGHT), (0.2, math.radians(20.0))),
        (BeamParams(n_nodes=20, scheme="newmark", drag=True, **TIGHT), (0.3, math.radians(35.0))),
        (BeamParams(n_nodes=20, scheme="implicit_euler", dt=1e-3, **TIGHT), (0.1, 0.1)),
    ],
)
def test_beam_launch_jacobian_matches_fd(params, action):
    """The beam (planar; the hand lets go over 25 ms, the clamp angle turns the whole beam):
    landing within 1e-4 relative of central differences, the release time within 2e-4. The
    contact force fades slowly, so the solver's error moves the release time far more than the
    landing: its differences take a longer step (1e-3, whose truncation error is about 1e-4; at
    1e-5 they scatter by 0.5 %)."""
    scene = BeamCatapult(params)
    sens = launch_sensitivities(scene, *action)
    assert sens.result.to_dict() | {"wall_time": 0} == scene.launch(*action).to_dict() | {
        "wall_time": 0
    }
    assert sens.actions == ("pull", "angle")
    fd_result, fd = launch_jacobian_fd(scene, *action)
    assert fd_result.range == sens.result.range
    assert relative_difference(sens.jacobian, fd) < 1e-4
    assert np.all(sens.jacobian[1] == 0.0)  # a planar launch has no lateral offset
    assert sens.jacobian[0, 0] > 1.0 and abs(sens.jacobian[0, 1]) > 0.1
    h = 1e-3
    for j in range(2):
        step = np.zeros(2)
        step[j] = h
        hi, lo = scene.launch(*(action + step)), scene.launch(*(action - step))
        fd_time = (hi.release_time - lo.release_time) / (2 * h)
        assert sens.release_time[j] == pytest.approx(fd_time, rel=2e-4)


def test_release_time_sensitivity_matches_fd():
    scene = YCatapult(REALISTIC)
    sens = launch_sensitivities(scene, *ACTION)
    h = 1e-5
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        hi, lo = scene.launch(*(ACTION + step)), scene.launch(*(ACTION - step))
        fd_time = (hi.release_time - lo.release_time) / (2 * h)
        fd_vel = (np.array(hi.release_velocity) - lo.release_velocity) / (2 * h)
        assert sens.release_time[j] == pytest.approx(fd_time, rel=1e-4, abs=1e-6)
        assert np.abs(sens.release_velocity[:, j] - fd_vel).max() < 1e-4 * np.abs(fd_vel).max()


# ---------------------------------------------------------------------------------- parameters
def landing_after(params, action) -> np.ndarray:
    result = YCatapult(params).launch(*action)
    assert result.status == "ok", result.message
    return np.array([result.range, result.lateral])


def changed(params, name: str, delta: float):
    """``params`` with the parameter ``name`` (a field, or a wind component) moved by ``delta``."""
    if name.startswith("wind_"):
        wind = list(params.wind)
        wind["xy".index(name[-1])] += delta
        return params.with_values(wind=tuple(wind))
    return params.with_values(**{name: getattr(params, name) + delta})


def parameter_fd(params, action, names) -> np.ndarray:
    """Central differences of the landing over the parameters, each with a relative step of
    1e-5 (the wind 1e-4 m/s)."""
    columns = []
    for name in names:
        step = 1e-4 if name.startswith("wind_") else 1e-5 * getattr(params, name)
        hi = landing_after(changed(params, name, step), action)
        lo = landing_after(changed(params, name, -step), action)
        columns.append((hi - lo) / (2 * step))
    return np.column_stack(columns)


@pytest.mark.parametrize("scheme", ["implicit_midpoint", "newmark"])
def test_parameter_jacobian_matches_fd(scheme):
    """The realistic preset (cable band, drag) in a wind: the landing's derivatives with respect
    to the band's modulus, the bird's mass and the wind within 1e-4 relative of central
    differences; asking for them leaves the action Jacobian as it is (to the flight's
    tolerance: its steps are error-controlled over all the columns)."""
    params = REALISTIC.with_values(scheme=scheme, wind=(1.5, -1.0, 0.0))
    scene = YCatapult(params)
    sens = launch_sensitivities(scene, *ACTION, parameters=True)
    assert sens.parameters == ("string_youngs_modulus", "bird_mass", "wind_x", "wind_y")
    plain = launch_sensitivities(scene, *ACTION)
    assert plain.parameters == () and plain.parameter_jacobian.shape == (2, 0)
    np.testing.assert_allclose(sens.jacobian, plain.jacobian, rtol=1e-8, atol=0.0)
    fd = parameter_fd(params, ACTION, sens.parameters)
    assert relative_difference(sens.parameter_jacobian, fd) < 1e-4
    # a heavier stone flies further against the same drag; a tail wind carries it further
    assert sens.parameter_jacobian[0, 2] > 0.05 and sens.parameter_jacobian[1, 3] > 0.05


def test_parameter_jacobian_of_a_bending_band_leaves_out_its_modulus():
    """A bending band's joint springs are not proportional to its modulus: the paper preset's
    sensitivities hold the bird's mass and the wind, which match central differences."""
    params = PAPER.with_values(drag=True, wind=(1.0, 0.5, 0.0), **TIGHT)
    sens = launch_sensitivities(YCatapult(params), *ACTION, parameters=True)
    assert sens.parameters == ("bird_mass", "wind_x", "wind_y")
    fd = parameter_fd(params, ACTION, sens.parameters)
    assert relative_difference(sens.parameter_jacobian, fd) < 1e-4


def test_modulus_derivative_is_the_difference_of_two_moduli():
    """The elastic gradient is linear in the band's modulus: its derivative is the difference of
    the gradients of two catapults with different band moduli, divided by the difference; a
    bending band, tied to the arms by joint springs, is refused."""
    scene = YCatapult(REALISTIC)
    model, rig, held = scene.hold(*ACTION)
    stiffer = YCatapult(
        REALISTIC.with_values(string_youngs_modulus=3.0 * REALISTIC.string_youngs_modulus)
    )
    model_3, _, _ = stiffer.hold(*ACTION)
    derivative = modulus_derivative(model, [rig.string.index])(held.state.q, held.state)
    no_load = np.zeros(model.n_dofs)
    gradients = [
        m.assemble(held.state.q, held.state, dead_load=no_load).residual for m in (model, model_3)
    ]
    expected = (gradients[1] - gradients[0]) / (2.0 * REALISTIC.string_youngs_modulus)
    assert np.abs(expected).max() * REALISTIC.string_youngs_modulus > 1.0  # N
    np.testing.assert_allclose(derivative[:, 0], expected, rtol=1e-9, atol=1e-12)
    paper_model, paper_rig, _ = YCatapult(PAPER).hold(*ACTION)
    with pytest.raises(ValueError, match="joint spring"):
        modulus_derivative(paper_model, [paper_rig.string.index])


def test_failed_launch_raises():
    scene = YCatapult(REALISTIC.with_values(max_time=0.005))  # the bird leaves after ~20 ms
    with pytest.raises(LaunchError, match="no_release") as info:
        launch_jacobian(scene, *ACTION)
    assert info.value.result.status == "no_release"
    with pytest.raises(LaunchError):
        launch_jacobian_fd(scene, *ACTION)


def test_a_bird_that_separates_as_the_hand_lets_go_has_no_derivative():
    # At this yawed, shallow pull of the paper preset the bird already separates in the hold:
    # it leaves at t = 0 with no push and drops behind the base, wherever the pull puts it.
    scene = YCatapult(PRESETS["paper"])
    action = (0.15, math.radians(30.0), math.radians(-12.0))
    launch = scene.launch(*action)
    assert launch.status == "ok" and launch.release_time < 1e-12 and launch.range < 0.0
    with pytest.raises(NotDifferentiableError, match="start of its step") as info:
        launch_jacobian(scene, *action)
    assert info.value.result.status == "ok"


def test_adaptive_steps_rejected():
    scene = YCatapult(REALISTIC.with_values(adaptive_tolerance=1e-6))
    with pytest.raises(ValueError, match="adaptive_tolerance"):
        launch_jacobian(scene, *ACTION)


def test_edge_tangents_match_the_model():
    model, _, held = YCatapult(PAPER).hold(*ACTION)
    t = edge_tangents(model, held.state.q)
    assert np.allclose(t, held.state.tangents, atol=1e-12)


def test_band_matmul_is_the_dense_product():
    """The band product (used for the elastic force changes) against the dense matrix, for a
    random non-symmetric band."""
    rng = np.random.default_rng(2)
    n, half_width = 40, 5
    band = BandMatrix(n, half_width)
    for j in range(n):
        for i in range(max(0, j - half_width), min(n, j + half_width + 1)):
            band.ab[band.offset + i - j, j] = rng.normal()
    x = rng.normal(size=(n, 3))
    assert np.allclose(band_matmul(band.ab, half_width, x), band.to_dense() @ x, atol=1e-13)
