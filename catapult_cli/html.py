"""An interactive 3-D animation of one launch in a self-contained HTML file (plotly).

``catapult launch ... --html FILE`` writes it: the structure and the bird from rest through the
hold, the release and the flight to the landing, the target if one was given, in two 3-D views
that the reader can turn and zoom: the catapult close up and the whole flight. A slider and
play/pause buttons step through the frames; each frame is a computed state (rest, the static
hold, the stored states of the release, the separation, then the sampled flight), none is
interpolated. plotly.js is embedded, so the file opens offline in any browser.

Units: m and s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from physics.extras import requires_extra

RELEASE_FRAMES = 30  # largest number of release states shown
FLIGHT_FRAMES = 30  # largest number of flight samples shown
FRAME_MS = 120  # display time of a frame when playing (ms)
COLOURS = {"frame": "#8c564b", "band": "#1f77b4", "beam": "#1f77b4"}
FRONT_CAMERA = {"x": 1.5, "y": -1.1, "z": 0.5}  # the catapult from in front, to one side
SIDE_CAMERA = {"x": -0.3, "y": -1.9, "z": 0.5}  # the flight from the side
SLIDER_LABELS = 8  # frames with a label under the slider (the title names every frame)


@dataclass(frozen=True)
class Part:
    """Rods drawn as one line: a name in the legend and each rod's node indices."""

    name: str
    rods: tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class Frame:
    """One animation frame: its label, node positions (n, 3) m and the bird's position."""

    label: str
    positions: np.ndarray
    bird: np.ndarray
    flight_samples: int  # samples of the flight path drawn so far


def launch_frames(launch: Any, bird_node: int) -> list[Frame]:
    """The frames of a launch (``YLaunch`` or ``BeamLaunch``): rest, hold, release, flight."""
    model, result = launch.model, launch.result
    rest = model.positions(model.rest_state())
    frames = [Frame("at rest", rest, rest[bird_node], 0)]
    hold = model.positions(launch.hold)
    frames.append(Frame("held", hold, hold[bird_node], 0))
    t0 = launch.hold.time
    path = [s for s in launch.release_path if s.time > t0]
    if launch.release is not None:
        path = [s for s in path if s.time < launch.release.time]
    for state in _thin(path, RELEASE_FRAMES):
        x = model.positions(state)
        frames.append(Frame(f"release, {1e3 * (state.time - t0):.1f} ms", x, x[bird_node], 0))
    if launch.release is None:
        return frames
    separated = model.positions(launch.release)
    t_sep = 1e3 * (launch.release.time - t0)
    frames.append(Frame(f"separation, {t_sep:.1f} ms", separated, separated[bird_node], 1))
    trajectory = np.array(result.trajectory) if result.trajectory else np.zeros((0, 3))
    if len(trajectory) < 2:
        return frames
    times = np.linspace(0.0, result.time_of_flight, len(trajectory))
    for k in _thin(list(range(1, len(trajectory))), FLIGHT_FRAMES):
        label = f"flight, {times[k]:.2f} s" if k < len(trajectory) - 1 else "landed"
        frames.append(Frame(label, separated, trajectory[k], k + 1))
    return frames


def _thin(items: Sequence, most: int) -> list:
    """At most ``most`` items, evenly spread, the last one kept."""
    if len(items) <= most:
        return list(items)
    picks = np.unique(np.linspace(0, len(items) - 1, most).round().astype(int))
    return [items[k] for k in picks]


def launch_figure(
    launch: Any,
    parts: Sequence[Part],
    bird_node: int,
    target: np.ndarray | None = None,
    title: str = "",
) -> Any:
    """The plotly figure: the catapult close up (left) and the whole flight (right)."""
    with requires_extra("plot"):
        import plotly.graph_objects as go
        from plotly.subplots import make_subplots

    frames = launch_frames(launch, bird_node)
    result = launch.result
    trajectory = np.array(result.trajectory) if result.trajectory else np.zeros((0, 3))
    figure = make_subplots(
        rows=1,
        cols=2,
        specs=[[{"type": "scene"}, {"type": "scene"}]],
        column_widths=[0.42, 0.58],
        subplot_titles=("catapult, close up", "flight"),
        horizontal_spacing=0.02,
    )
    first = frames[0]
    moving = _moving_data(go, parts, first, trajectory)  # the close-up's traces, then the flight's
    for k, trace in enumerate(moving):
        figure.add_trace(trace, row=1, col=1 if k < len(parts) + 1 else 2)
    n_moving = len(moving)
    far = _flight_box(frames, trajectory, target)
    static = [_ground_trace(go, far)]
    if len(trajectory):
        static.append(_path_trace(go, trajectory))
        end = trajectory[-1]
        static.append(_marker(go, end, "landing", "#d62728", "diamond", 5))
    if target is not None:
        static.append(_target_trace(go, np.array([*target, 0.0]), far))
    for trace in static:
        figure.add_trace(trace, row=1, col=2)
    figure.frames = [
        go.Frame(
            name=str(k),
            data=_moving_data(go, parts, frame, trajectory),
            traces=list(range(n_moving)),
            layout={"title": {"text": f"{title}<br><sub>{frame.label}</sub>"}},
        )
        for k, frame in enumerate(frames)
    ]
    near = _box([f.positions for f in frames], margin=0.05)
    figure.update_layout(
        title={"text": f"{title}<br><sub>{first.label}</sub>"},
        scene=_scene_layout(near, FRONT_CAMERA),
        scene2=_scene_layout(far, SIDE_CAMERA),
        legend={"orientation": "h", "x": 0.5, "xanchor": "center", "y": -0.2},
        margin={"l": 0, "r": 0, "t": 80, "b": 0},
        updatemenus=[_buttons()],
        sliders=[_slider(frames)],
    )
    return figure


def _moving_data(go, parts: Sequence[Part], frame: Frame, trajectory: np.ndarray) -> list:
    """The traces a frame moves: the parts and the bird close up, then in the flight view with
    the path flown so far."""
    data = []
    for near in (True, False):
        data += [_part_trace(go, part, frame.positions, near) for part in parts]
        data.append(_bird_trace(go, frame.bird, near))
    data.append(_trail_trace(go, trajectory[: frame.flight_samples]))
    return data


def _part_trace(go, part: Part, positions: np.ndarray, near: bool) -> Any:
    """The rods of a part as one line, rods separated by gaps."""
    points: list[list[float | None]] = []
    for nodes in part.rods:
        points += positions[list(nodes)].tolist() + [[None, None, None]]
    x, y, z = (list(c) for c in zip(*points, strict=True))
    return go.Scatter3d(
        x=x,
        y=y,
        z=z,
        mode="lines",
        name=part.name,
        legendgroup=part.name,
        showlegend=near,
        line={"color": COLOURS.get(part.name, "#7f7f7f"), "width": 7 if near else 4},
    )


def _bird_trace(go, bird: np.ndarray, near: bool) -> Any:
    return go.Scatter3d(
        x=[bird[0]],
        y=[bird[1]],
        z=[bird[2]],
        mode="markers",
        name="bird",
        legendgroup="bird",
        showlegend=near,
        marker={"color": "#d62728", "size": 6},
    )


def _trail_trace(go, trail: np.ndarray) -> Any:
    """The flight path flown so far."""
    return go.Scatter3d(
        x=trail[:, 0].tolist(),
        y=trail[:, 1].tolist(),
        z=trail[:, 2].tolist(),
        mode="lines",
        name="flown",
        showlegend=False,
        line={"color": "#d62728", "width": 4},
    )


def _path_trace(go, trajectory: np.ndarray) -> Any:
    return go.Scatter3d(
        x=trajectory[:, 0],
        y=trajectory[:, 1],
        z=trajectory[:, 2],
        mode="lines",
        name="flight path",
        line={"color": "#7f7f7f", "width": 2, "dash": "dash"},
    )


def _marker(go, point: np.ndarray, name: str, colour: str, symbol: str, size: int) -> Any:
    return go.Scatter3d(
        x=[point[0]],
        y=[point[1]],
        z=[point[2]],
        mode="markers",
        name=name,
        marker={"color": colour, "symbol": symbol, "size": size},
    )


def _target_trace(go, target: np.ndarray, box: np.ndarray) -> Any:
    """The target: a pole with a flag-like marker on top, a tenth of the view's height."""
    top = target + [0.0, 0.0, 0.1 * float(box[1, 2] - box[0, 2])]
    return go.Scatter3d(
        x=[target[0], top[0]],
        y=[target[1], top[1]],
        z=[target[2], top[2]],
        mode="lines+markers",
        name="target",
        line={"color": "#2ca02c", "width": 5},
        marker={"color": "#2ca02c", "size": [3, 7], "symbol": "diamond"},
    )


def _ground_trace(go, box: np.ndarray) -> Any:
    """The ground z = 0 under the flight box, as a flat grey rectangle."""
    (x0, y0, _), (x1, y1, _) = box
    return go.Mesh3d(
        x=[x0, x1, x1, x0],
        y=[y0, y0, y1, y1],
        z=[0.0, 0.0, 0.0, 0.0],
        i=[0, 0],
        j=[1, 2],
        k=[2, 3],
        color="#b5c99a",
        opacity=0.4,
        name="ground",
        hoverinfo="skip",
    )


def _box(points: Sequence[np.ndarray], margin: float) -> np.ndarray:
    """(2, 3) lower and upper corners around the points, the ground included, widened by
    ``margin`` (m) and to at least a quarter of the largest side on every axis."""
    stacked = np.vstack([np.atleast_2d(p) for p in points])
    low = np.minimum(stacked.min(axis=0), [np.inf, np.inf, 0.0]) - margin
    high = stacked.max(axis=0) + margin
    side = float(np.max(high - low))
    centre = 0.5 * (low + high)
    half = np.maximum(0.5 * (high - low), 0.125 * side)
    low, high = centre - half, centre + half
    low[2] = min(low[2], 0.0)
    return np.array([low, high])


def _flight_box(frames: Sequence[Frame], trajectory: np.ndarray, target: Any) -> np.ndarray:
    """The flight view's box: the structure, the flight and the target, with a margin of 5 %
    of its largest side (at least 5 cm)."""
    points = np.vstack([frames[-1].positions, trajectory.reshape(-1, 3)])
    if target is not None:
        points = np.vstack([points, [*target, 0.0]])
    size = max(float(np.ptp(points, axis=0).max()), 1.0)
    return _box([points], margin=0.05 * size)


def _scene_layout(box: np.ndarray, camera: dict) -> dict:
    (x0, y0, z0), (x1, y1, z1) = box
    return {
        "xaxis": {"title": "x (m)", "range": [x0, x1], "autorange": False},
        "yaxis": {"title": "y (m)", "range": [y0, y1], "autorange": False},
        "zaxis": {"title": "z (m)", "range": [z0, z1], "autorange": False},
        "aspectmode": "manual",
        "aspectratio": dict(zip("xyz", (box[1] - box[0]) / np.max(box[1] - box[0]), strict=True)),
        "camera": {"eye": camera},
    }


def _buttons() -> dict:
    play = {"frame": {"duration": FRAME_MS, "redraw": True}, "fromcurrent": True}
    pause = {"frame": {"duration": 0, "redraw": False}, "mode": "immediate"}
    return {
        "type": "buttons",
        "showactive": False,
        "x": 0.0,
        "y": 0.0,
        "xanchor": "left",
        "yanchor": "top",
        "buttons": [
            {"label": "play", "method": "animate", "args": [None, play]},
            {"label": "pause", "method": "animate", "args": [[None], pause]},
        ],
    }


def _slider(frames: Sequence[Frame]) -> dict:
    """One step per frame; a few of them labelled, so that the labels do not overlap."""
    step = {"frame": {"duration": 0, "redraw": True}, "mode": "immediate"}
    every = max(1, round(len(frames) / SLIDER_LABELS))
    return {
        "x": 0.12,
        "len": 0.86,
        "y": 0.0,
        "currentvalue": {"visible": False},
        "steps": [
            {
                "label": frame.label if k % every == 0 or k == len(frames) - 1 else "",
                "method": "animate",
                "args": [[str(k)], step],
            }
            for k, frame in enumerate(frames)
        ],
    }


def write_launch_html(
    launch: Any,
    parts: Sequence[Part],
    bird_node: int,
    path: str | Path,
    target: np.ndarray | None = None,
    title: str = "",
) -> None:
    """Write the animation of a launch to ``path``, one self-contained HTML file."""
    figure = launch_figure(launch, parts, bird_node, target, title)
    figure.write_html(
        str(path), include_plotlyjs=True, full_html=True, auto_play=False, div_id="launch"
    )
