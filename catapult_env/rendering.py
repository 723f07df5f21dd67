"""The environments' frames: the catapult close up (side view), the flight from the side and,
with lateral targets, from above; the target and its hit radius on the ground.

Rods are drawn by :mod:`catapult_plot.rods`; matplotlib is imported when a frame is drawn.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from catapult_env.base import BareLaunch
from catapult_plot.rods import agg_figure, draw_rods, figure_rgb

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from physics.scenes.base import Launch

FIGURE_SIZE = (9.6, 3.6)  # inches; at FIGURE_DPI the frame is 768 x 288 pixels
FIGURE_DPI = 80


class Frame(NamedTuple):
    """What a frame shows: the launch (None before the first step; a launch with only a
    result, e.g. the launch map's, has no structure to draw), the target (x, y) and hit radius
    (m), whether targets are lateral, and the miss (m; None for a failed launch)."""

    launch: Launch | BareLaunch | None
    target: np.ndarray
    hit_radius: float
    lateral: bool
    miss: float | None


def rgb_array(frame: Frame) -> np.ndarray:
    """The frame as an (H, W, 3) uint8 array."""
    figure = agg_figure(FIGURE_SIZE, FIGURE_DPI)
    draw(figure, frame)
    return figure_rgb(figure)


def show(frame: Frame, figure: Figure | None, fps: float) -> Figure:
    """The frame in a matplotlib window (``figure``, or a new one), shown for ``1 / fps`` s;
    returns the window's figure."""
    import matplotlib.pyplot as plt

    if figure is None:
        figure = plt.figure(figsize=FIGURE_SIZE, dpi=FIGURE_DPI)
    figure.clear()
    draw(figure, frame)
    plt.pause(1.0 / fps)
    return figure


def close(figure: Figure) -> None:
    """Close a window :func:`show` opened."""
    import matplotlib.pyplot as plt

    plt.close(figure)


def draw(figure: Figure, frame: Frame) -> None:
    """The catapult close up, the flight from the side and (lateral targets) from above."""
    views = (2, 1) if frame.lateral else (2,)
    axes = figure.subplots(1, 1 + len(views), gridspec_kw={"width_ratios": [1, *[2] * len(views)]})
    _draw_structure(axes[0], frame.launch)
    for ax, view in zip(axes[1:], views, strict=True):
        _draw_flight(ax, view, frame)
    figure.suptitle(caption(frame), fontsize=10)
    figure.tight_layout()


def _draw_structure(ax: Axes, launch: Launch | BareLaunch | None) -> None:
    ax.set_title("catapult, side view", fontsize=9)
    ax.axhline(0.0, color="0.5", lw=1)
    ax.set_aspect("equal", adjustable="datalim")
    if launch is None or isinstance(launch, BareLaunch):
        text = "no launch yet" if launch is None else "no structure to draw"
        ax.text(0.5, 0.5, text, ha="center", transform=ax.transAxes)
        return
    shapes = [(launch.model.rest_state(), "0.7", "rest"), (launch.hold, "tab:blue", "hold")]
    if launch.release is not None:
        shapes.append((launch.release, "tab:orange", "separation"))
    for state, color, label in shapes:
        draw_rods(ax, launch.model, state, "side", label=label, color=color, lw=2)
    if launch.result.release_position is not None:
        ax.plot(*np.array(launch.result.release_position)[[0, 2]], "ro", ms=5, label="bird")
    ax.legend(fontsize=7)


def _draw_flight(ax: Axes, view: int, frame: Frame) -> None:
    """Flight against x: height (``view`` 2) or lateral offset (``view`` 1)."""
    from matplotlib.patches import Circle

    ax.set_title(f"flight, {'side' if view == 2 else 'top'} view", fontsize=9)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel(f"{'xyz'[view]} (m)", fontsize=8)
    ax.axhline(0.0, color="0.5", lw=1)
    target = np.array([frame.target[0], frame.target[1], 0.0])
    if view == 1:
        ax.add_patch(Circle(tuple(target[:2]), frame.hit_radius, color="tab:green", alpha=0.3))
    else:
        reach = target[0] + frame.hit_radius * np.array([-1.0, 1.0])
        ax.plot(reach, [0.0, 0.0], color="tab:green", lw=6, alpha=0.5)
    ax.plot(target[0], target[view], "gx", ms=9, mew=2, label="target")
    ax.plot(0.0, 0.0, "ks", ms=5, label="catapult")
    trajectory = frame.launch.result.trajectory if frame.launch is not None else []
    if trajectory:
        path = np.array(trajectory)
        ax.plot(path[:, 0], path[:, view], "k--", lw=1, label="flight")
        ax.plot(path[-1, 0], path[-1, view], "rv", ms=7, label="landing")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.1)
    ax.legend(fontsize=7, loc="upper left")


def caption(frame: Frame) -> str:
    """The target, and where the launch landed and by how much it missed."""
    target = f"target ({frame.target[0]:.2f}, {frame.target[1]:.2f}) m"
    if frame.launch is None:
        return target
    result = frame.launch.result
    if frame.miss is None:
        return f"{target}: launch {result.status}"
    landed = f"landed at ({result.range:.2f}, {result.lateral:.2f}) m"
    return f"{target}, {landed}, miss {frame.miss:.2f} m"
