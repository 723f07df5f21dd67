"""Test structures shared by several test modules (geometry only; no reference results)."""

from __future__ import annotations

from physics import Model, Rectangle, RodNetwork
from physics.materials import SEED_STEEL

L = 1.0  # m, cantilever length
STRIP = Rectangle(width=0.03, thickness=0.0035)  # the seed steel strip, thickness along m1


def cantilever(n_nodes, *, planar=True, gravity=0.0, damping=0.0):
    """The seed strip, straight along +x from the origin, clamped at its start: (model, rod)."""
    net = RodNetwork(planar=planar)
    start, end = ([0.0, 0.0], [L, 0.0]) if planar else ([0.0, 0.0, 0.0], [L, 0.0, 0.0])
    hint = None if planar else [0.0, 0.0, 1.0]
    rod = net.add_rod(
        section=STRIP, material=SEED_STEEL, start=start, end=end, n_nodes=n_nodes, m1_hint=hint
    )
    net.clamp(rod, end="start")
    return Model(net, gravity=gravity, damping=damping), rod
