"""Plots of rod networks, beside the layers: used by the ``catapult`` command's figures and the
environments' ``render``. Matplotlib (the ``[plot]`` extra) is imported only when a figure is
made, so importing this package costs nothing."""

from catapult_plot.rods import (
    VIEWS,
    agg_figure,
    draw_rods,
    figure_rgb,
    move_rods,
    pyplot,
    view_axes,
)

__all__ = ["VIEWS", "agg_figure", "draw_rods", "figure_rgb", "move_rods", "pyplot", "view_axes"]
