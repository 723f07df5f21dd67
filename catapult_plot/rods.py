"""Rods drawn as polylines through their nodes, in a side, top or front view (m).

Every function takes matplotlib axes or figures made by the caller, or makes them with
:func:`pyplot` or :func:`agg_figure`, which import matplotlib when called.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from physics.extras import requires_extra

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from physics.model import Model
    from physics.network import Rod
    from physics.state import RodState

# (horizontal, vertical) coordinates of each view: x downrange, y to the left, z up.
VIEWS = {"side": (0, 2), "top": (0, 1), "front": (1, 2)}


def draw_rods(
    ax: Axes,
    model: Model,
    state: RodState,
    view: str = "side",
    rods: Iterable[Rod] | None = None,
    label: str | None = None,
    **style: Any,
) -> list[Line2D]:
    """Draw ``rods`` (default: every rod of the model) at ``state`` in a view of ``VIEWS``,
    one line each in ``style`` (matplotlib line properties), ``label`` on the first; returns
    the lines."""
    h, v = VIEWS[view]
    x = model.positions(state)
    lines: list[Line2D] = []
    for k, rod in enumerate(model.network.rods if rods is None else rods):
        p = x[list(rod.nodes)]
        lines += ax.plot(p[:, h], p[:, v], label=label if k == 0 else None, **style)
    return lines


def move_rods(
    lines: Sequence[Line2D],
    model: Model,
    state: RodState,
    rods: Sequence[Rod],
    view: str = "side",
) -> None:
    """Move the lines :func:`draw_rods` drew of ``rods`` (in order) to ``state`` (for
    animations)."""
    h, v = VIEWS[view]
    x = model.positions(state)
    for line, rod in zip(lines, rods, strict=True):
        nodes = list(rod.nodes)
        line.set_data(x[nodes, h], x[nodes, v])


def view_axes(ax: Axes, title: str, view: str, points: np.ndarray, margin: float) -> None:
    """Title, unit labels and equal-scale limits around ``points`` (m, (n, 3)) with
    ``margin`` (m) in a view of ``VIEWS``; the ground line in views with z up."""
    h, v = VIEWS[view]
    ax.set_title(title)
    ax.set_xlabel(f"{'xyz'[h]} (m)")
    ax.set_ylabel(f"{'xyz'[v]} (m)")
    low, high = points.min(axis=0) - margin, points.max(axis=0) + margin
    ax.set_xlim(low[h], high[h])
    ax.set_ylim(min(low[v], 0.0) if v == 2 else low[v], high[v])
    ax.set_aspect("equal", adjustable="box")
    if v == 2:
        ax.axhline(0.0, color="0.5", lw=1)


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend, for figures written to files.
    Raises :class:`~physics.extras.MissingExtraError` without the ``plot`` extra."""
    with requires_extra("plot"):
        import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def agg_figure(figsize: tuple[float, float], dpi: float) -> Figure:
    """A figure (inches, dots per inch) on its own Agg canvas, outside pyplot's state."""
    with requires_extra("plot"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def figure_rgb(figure: Figure) -> np.ndarray:
    """The figure drawn on its canvas, as an (H, W, 3) uint8 array."""
    canvas: Any = figure.canvas  # an Agg canvas (agg_figure, pyplot's Agg backend)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
