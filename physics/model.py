"""The discrete model of a rod network: degrees of freedom, springs, masses and constraints.

:class:`Model` turns a :class:`~physics.network.RodNetwork` into

* degrees of freedom: the coordinates of every node (2 in a planar network, 3 otherwise) and, in
  3-D, one twist angle per edge; numbered by reverse Cuthill-McKee so the Jacobian is banded;
* springs: a stretching spring per edge, a bend(-twist) spring at every interior node of a rod,
  one at a joint for every pair of edges that meet there (rest curvature and twist from the
  initial geometry, so a joint keeps its angles), and one at each clamp;
* lumped masses (half of each adjacent edge, plus point masses) and edge rotational inertias;
* fixed degrees of freedom: clamps, pinned nodes and nodes whose position is prescribed.

A clamp is modelled by a fixed *ghost* node one edge length behind the clamped end, joined to it by
a fixed ghost edge: the bend-twist spring between the ghost edge and the rod's end edge holds the
end's orientation. Only the half of that spring's Voronoi cell that lies inside the rod is counted,
which keeps the clamp second-order accurate.

:meth:`Model.assemble` computes, for the Newton solvers, the residual and Jacobian of

    c M (y - y_tilde) + grad E(y) - f_dead - f_moment(y) = 0,

the form shared by statics (``c = 0``) and every implicit time stepper.
"""

from __future__ import annotations

import copy
import hashlib
from typing import NamedTuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, reverse_cuthill_mckee

from physics import bending, frames
from physics.assembly import assembly_kernel, frames_kernel, stretch_energies
from physics.banded import BandMatrix
from physics.joints import build_joint_springs
from physics.network import RodNetwork
from physics.state import Loads, RodState
from physics.validation import check_finite_array, check_nonnegative

STANDARD_GRAVITY = 9.80665  # m/s^2
_NO_DIRECTORS = np.zeros((0, 3))  # planar models carry no reference directors
_NO_VALUES = np.zeros(0)
#: tangents, directors, reference twists, edge angles
Frames = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class Evaluation(NamedTuple):
    """Residual (N, N m), merit (J), Jacobian and the frames at the evaluated configuration.

    ``potential`` is the incremental potential whose gradient the residual is (elastic energy,
    minus the work of the dead loads, plus the inertial term
    ``c/2 (y - y_tilde)^T M (y - y_tilde)``). ``elastic`` holds the stretch, bend and twist
    energies (J), ``inertia`` the norm of the inertial force ``c M (y - y_tilde)`` (N), and
    ``reactions`` the residual at the fixed DOFs (``Model.fixed_dofs``) before they were
    constrained: the forces (N) and torques (N m) the supports exert at an equilibrium.
    """

    residual: np.ndarray
    potential: float
    jacobian: BandMatrix | None
    tangents: np.ndarray
    directors: np.ndarray
    ref_twist: np.ndarray
    edge_angles: np.ndarray
    elastic: np.ndarray = np.zeros(3)
    inertia: float = 0.0
    reactions: np.ndarray = np.zeros(0)


_ORDERINGS: dict[tuple[int, bytes], np.ndarray] = {}  # :func:`_ordering`'s, by pattern
MAX_ORDERINGS = 64  # patterns kept; the oldest goes first


def _ordering(n_dofs: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """:func:`_narrow_band_ordering` of the ``n_dofs`` x ``n_dofs`` sparsity pattern with
    entries at ``rows, cols`` (read-only), kept per pattern: the ordering depends on the
    connectivity alone, which a scene that builds its model for each launch (the beam, at its
    clamp angle) has the same every time."""
    digest = hashlib.blake2b(rows.tobytes(), digest_size=16)
    digest.update(cols.tobytes())
    key = (n_dofs, digest.digest())
    index = _ORDERINGS.get(key)
    if index is None:
        graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_dofs, n_dofs)).tocsr()
        index = _narrow_band_ordering(graph, rows, cols)
        index.setflags(write=False)
        if len(_ORDERINGS) >= MAX_ORDERINGS:
            del _ORDERINGS[next(iter(_ORDERINGS))]
        _ORDERINGS[key] = index
    return index


def _narrow_band_ordering(graph, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """New index of every DOF: the narrowest band among reverse Cuthill-McKee orderings from
    scipy's start and from the ends of breadth-first sweeps (pseudo-peripheral DOFs).

    The band factorisation costs ``n`` times the half-width squared, and a rod network with a
    loop (the Y catapult's string closes one between the arm tips) is ordered narrower from some
    starts than from others.
    """
    n = graph.shape[0]

    def width(order):
        index = np.empty(n, dtype=np.int64)
        index[order] = np.arange(n)
        return int(np.max(np.abs(index[rows] - index[cols]))), index

    best = width(reverse_cuthill_mckee(graph, symmetric_mode=True))
    starts = {0, n - 1, int(np.argmin(np.diff(graph.indptr)))}
    for start in list(starts):  # the far end of a sweep from each start
        levels = breadth_first_order(graph, start, directed=False, return_predecessors=False)
        starts.add(int(levels[-1]))
    for start in starts:
        best = min(best, width(_cuthill_mckee(graph, start)[::-1]), key=lambda b: b[0])
    return best[1]


def _cuthill_mckee(graph, start: int) -> np.ndarray:
    """Cuthill-McKee order of a connected-or-not graph (CSR) from ``start``: breadth first,
    neighbours by increasing degree, other components after."""
    n = graph.shape[0]
    degree = np.diff(graph.indptr)
    seen = np.zeros(n, dtype=bool)
    order = []
    for root in [start, *np.argsort(degree, kind="stable")]:
        if seen[root]:
            continue
        seen[root] = True
        queue = [int(root)]
        head = 0
        while head < len(queue):
            v = queue[head]
            head += 1
            nbrs = graph.indices[graph.indptr[v] : graph.indptr[v + 1]]
            nbrs = nbrs[~seen[nbrs]]
            nbrs = nbrs[np.argsort(degree[nbrs], kind="stable")]
            seen[nbrs] = True
            queue.extend(int(w) for w in nbrs)
        order.extend(queue)
    return np.array(order, dtype=np.int64)


class Model:
    """Degrees of freedom, springs and masses of a rod network.

    State: a model holds no state of a computation. :meth:`assemble` returns everything it
    computes (residual, Jacobian, frames, energies) in its :class:`Evaluation`, and
    :meth:`energies` assembles at the state it is given. What a model does hold, besides its
    fixed geometry, springs and DOF map, are its *constraints and masses*: which DOFs are fixed
    (clamps, pins and the prescribed nodes), the prescribed positions, and the point masses
    (``fixed``, ``fixed_dofs``, ``prescribed_nodes``, ``point_masses``, ``node_mass``, ``mass``,
    ``gravity_vector``). A model never changes them once built: :meth:`holding`,
    :meth:`released` and :meth:`with_point_mass` return a copy with them changed (sharing the
    geometry, springs and compiled-kernel inputs, so a copy costs a few small arrays), and
    :func:`~physics.statics.solve_static` returns the model that holds its prescribed nodes
    (``StaticResult.model``).

    Args:
        network: the geometry; its initial shape is the stress-free rest shape.
        gravity: gravitational acceleration (m/s^2), acting along -z.
        damping: mass-proportional viscous damping rate (1/s): force ``-damping * M v``.
    """

    def __init__(
        self, network: RodNetwork, *, gravity: float = STANDARD_GRAVITY, damping: float = 0.0
    ) -> None:
        self.gravity = check_nonnegative("gravity", gravity)
        self.damping = check_nonnegative("damping", damping)
        self.planar = network.planar
        self.dim = network.dim
        self.network = network
        self._check_joints(network)
        self.x0 = np.array(network.positions, dtype=float)
        self._build_edges(network)
        self._add_clamps(network)
        self._build_frames(network)
        self._build_stencils(network)
        self._build_dofs()
        self._build_masses(network)
        self._build_fixed(network)
        self._rest_state = self._make_rest_state()
        # size of the structure (m): the diagonal of its rest bounding box
        self.length_scale = float(np.linalg.norm(np.ptp(self.x0, axis=0)))

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _check_joints(network: RodNetwork) -> None:
        uses = np.zeros(network.n_nodes, dtype=int)
        for rod in network.rods:
            uses[list(rod.nodes)] += 1
        for k, j in enumerate(network.joints):
            if uses[j] < 2:
                raise ValueError(
                    f"joint {k} (node {j}) joins {uses[j]} rod(s); a joint must join at least "
                    "2 rods"
                )
        if not network.rods:
            raise ValueError("the network has no rods")

    def _build_edges(self, network: RodNetwork) -> None:
        """The real edges, rod after rod, and their rest lengths and stretching laws."""
        pieces: list[tuple[np.ndarray, ...]] = []
        self.rod_edges: list[np.ndarray] = []
        first = 0
        for rod in network.rods:
            nodes = np.array(rod.nodes, dtype=np.int64)
            pairs = np.column_stack([nodes[:-1], nodes[1:]])
            m = len(pairs)
            pieces.append((
                pairs,
                np.full(m, rod.index),
                np.linalg.norm(self.x0[pairs[:, 1]] - self.x0[pairs[:, 0]], axis=1),
                np.full(m, rod.material.youngs_modulus * rod.section.area),
                np.full(m, rod.tension_only),
                np.full(m, rod.stretch_law == "neo_hookean"),
            ))  # fmt: skip
            self.rod_edges.append(np.arange(first, first + m))
            first += m
        pairs, rod_of, l0, ea, tension, neo = (np.concatenate(a) for a in zip(*pieces, strict=True))
        self.n_real_edges = first
        self.edge_nodes = pairs
        self.edge_rod = rod_of.astype(np.int64)
        self.rest_length = l0
        self.axial_stiffness = ea
        self.tension_only = tension.astype(np.bool_)
        self.neo_hookean = neo.astype(np.bool_)

    def _add_clamps(self, network: RodNetwork) -> None:
        """Append a fixed ghost node and ghost edge behind every clamped end."""
        x = list(self.x0)
        extra_edges: list[tuple[int, int]] = []
        extra_rod: list[int] = []
        self.ghost_nodes: list[int] = []
        self.clamp_stencils: list[tuple[int, int, int, int, int]] = []
        for clamp in network.clamps:
            rod = network.rods[clamp.rod]
            edges = self.rod_edges[rod.index]
            ghost = len(x)
            ghost_edge = self.n_real_edges + len(extra_edges)
            if clamp.end == "start":
                n0, n1 = rod.nodes[0], rod.nodes[1]
                x.append(2 * self.x0[n0] - self.x0[n1])
                extra_edges.append((ghost, n0))
                self.clamp_stencils.append((ghost, n0, n1, ghost_edge, edges[0]))
            else:
                n0, n1 = rod.nodes[-1], rod.nodes[-2]
                x.append(2 * self.x0[n0] - self.x0[n1])
                extra_edges.append((n0, ghost))
                self.clamp_stencils.append((n1, n0, ghost, edges[-1], ghost_edge))
            extra_rod.append(rod.index)
            self.ghost_nodes.append(ghost)
        self.x0 = np.array(x)
        self.n_nodes = len(x)
        if extra_edges:
            self.edge_nodes = np.vstack([self.edge_nodes, np.array(extra_edges, dtype=np.int64)])
            self.edge_rod = np.concatenate([self.edge_rod, extra_rod])
        self.n_edges = len(self.edge_nodes)
        self.ghost_edges = np.arange(self.n_real_edges, self.n_edges)

    def _build_frames(self, network: RodNetwork) -> None:
        """Rest tangents and twist-free reference directors of every edge."""
        e = self.x0[self.edge_nodes[:, 1]] - self.x0[self.edge_nodes[:, 0]]
        self.rest_edge_length = np.linalg.norm(e, axis=1)
        self.t0 = e / self.rest_edge_length[:, None]
        self.u0 = np.zeros((self.n_edges, 3))
        if self.planar:
            return
        anchors: dict[int, tuple[int, float]] = {}  # node -> (framed edge, +1 if it points in)
        for rod in network.rods:
            edges = self.rod_edges[rod.index]
            t = self.t0[edges]
            start, end = rod.nodes[0], rod.nodes[-1]
            if rod.m1_hint is not None:
                u = frames.space_parallel_directors(
                    t, frames.initial_director(t[0], np.array(rod.m1_hint))
                )
            elif start in anchors:
                u = frames.space_parallel_directors(t, self._seed(anchors[start], t[0]))
            elif end in anchors:
                # frame the rod from its end, continuing the neighbour's frame, then walk back
                reversed_t = -t[::-1]  # a flipped edge keeps its director
                seed = self._seed(anchors[end], reversed_t[0])
                u = frames.space_parallel_directors(reversed_t, seed)[::-1]
            else:
                u = frames.space_parallel_directors(t, frames.initial_director(t[0], None))
            self.u0[edges] = u
            anchors.setdefault(start, (edges[0], -1.0))
            anchors.setdefault(end, (edges[-1], 1.0))
        for ghost_edge, (_, _, _, ea, eb) in zip(
            self.ghost_edges, self.clamp_stencils, strict=True
        ):
            real = eb if ea == ghost_edge else ea
            self.u0[ghost_edge] = self.u0[real]

    def _seed(self, anchor: tuple[int, float], leaving: np.ndarray) -> np.ndarray:
        """A director for an edge leaving a joint along ``leaving``: the framed neighbour's
        (oriented into the joint), parallel transported.

        So the joint's rest reference twist is zero and the bend-twist spring compares material
        frames that line up (exactly so in a planar network).
        """
        edge, points_in = anchor
        u = frames.parallel_transport(self.u0[edge], self.t0[edge] * points_in, leaving)
        return frames.initial_director(leaving, u)

    def _build_stencils(self, network: RodNetwork) -> None:
        """The bending (and twisting) stencils: each rod's interior ones, the clamps', the
        joints' (rows of n0, n1, n2, e_a, e_b, s_a, s_b, voronoi length, k1, k2, kt)."""
        st = []  # the clamps' rows

        def stiff(rod_index: int) -> np.ndarray:
            rod = network.rods[rod_index]
            if not rod.bending:
                return np.zeros(3)
            e_mod, g_mod = rod.material.youngs_modulus, rod.material.shear_modulus
            sec = rod.section
            return np.array([e_mod * sec.I1, e_mod * sec.I2, g_mod * sec.J])

        blocks = []  # each rod's interior stencils, as rows of st
        for rod in network.rods:
            edges = self.rod_edges[rod.index]
            k = stiff(rod.index)
            if not k.any():
                continue
            nodes = np.array(rod.nodes, dtype=float)
            before, after = edges[:-1], edges[1:]  # each stencil's two edges
            block = np.empty((len(before), 11))
            block[:, 0], block[:, 1], block[:, 2] = nodes[:-2], nodes[1:-1], nodes[2:]
            block[:, 3], block[:, 4], block[:, 5:7] = before, after, 1.0
            block[:, 7] = 0.5 * (self.rest_length[before] + self.rest_length[after])
            block[:, 8:] = k
            blocks.append(block)
        for n0, n1, n2, ea, eb in self.clamp_stencils:
            real = eb if ea in self.ghost_edges else ea
            k = stiff(int(self.edge_rod[real]))
            if k.any():
                st.append((n0, n1, n2, ea, eb, 1.0, 1.0, 0.5 * self.rest_length[real], *k))
        self.joint_springs = build_joint_springs(self, network, stiff)
        joint_rows = [(*stencil, 0.0, 0.0, 0.0) for stencil in self.joint_springs.stencils]
        blocks += [np.array(rows, dtype=float).reshape(-1, 11) for rows in (st, joint_rows)]
        # stencils with their own (diagonal) stiffness: the rods' and the clamps'
        self.n_regular = sum(map(len, blocks[:-1]))
        self._pack_joints()
        self._all_terms = (  # what kernel_geometry sums: every edge, stencil and joint
            np.arange(self.n_real_edges),
            np.arange(self.n_regular),
            np.arange(len(self.joint_ptr) - 1),
        )
        self._terms: dict[tuple[int, ...], tuple] = {}  # kernel_geometry's, by DOFs touched
        arr = np.concatenate(blocks)
        self.st_nodes = arr[:, 0:3].astype(np.int64)
        self.st_edges = arr[:, 3:5].astype(np.int64)
        self.st_signs = np.ascontiguousarray(arr[:, 5:7])
        self.voronoi = arr[:, 7].copy()
        self.n_stencils = len(arr)
        if self.planar:
            self.bend_stiffness = arr[:, 8].copy()
            self.bend_k = self.bend_stiffness / self.voronoi
            self.kappa_bar = np.zeros(self.n_stencils)
            bending.planar_curvature(self.x0, self.st_nodes, self.kappa_bar)
            self.twist_k = self.twist_bar = _NO_VALUES  # no twist in a plane
        else:
            self.bend_stiffness = np.ascontiguousarray(arr[:, 8:10])
            self.twist_stiffness = arr[:, 10].copy()
            self.bend_k = self.bend_stiffness / self.voronoi[:, None]
            self.twist_k = self.twist_stiffness / self.voronoi
            m1, m2 = self.u0.copy(), np.cross(self.t0, self.u0)
            self.kappa_bar = np.zeros((self.n_stencils, 2))
            bending.material_curvatures(
                self.x0, self.st_nodes, self.st_edges, self.st_signs, m1, m2, self.kappa_bar
            )
            self.twist_bar = np.zeros(self.n_stencils)
            frames.reference_twist(
                self.t0,
                self.u0,
                self.st_edges,
                self.st_signs,
                np.zeros(self.n_stencils),
                self.twist_bar,
            )

    def _pack_joints(self) -> None:
        """The joint springs as flat arrays for the kernels: ``joint_ptr`` holds each joint's
        first stencil (and the end), ``joint_h`` the stiffness matrices one after another,
        ``joint_h_ptr`` where each starts."""
        springs = self.joint_springs
        self.joint_ptr = self.n_regular + np.concatenate([[0], np.cumsum(springs.sizes)])
        self.joint_ptr = self.joint_ptr.astype(np.int64)
        flat = [h.ravel() for h in springs.matrices]
        self.joint_h = np.concatenate(flat) if flat else np.zeros(0)
        self.joint_h_ptr = np.concatenate([[0], np.cumsum([len(f) for f in flat])])
        self.joint_h_ptr = self.joint_h_ptr.astype(np.int64)

    def _build_dofs(self) -> None:
        d = self.dim
        natural_node = np.arange(self.n_nodes * d).reshape(self.n_nodes, d)
        n_dofs = self.n_nodes * d + (0 if self.planar else self.n_edges)
        natural_edge = self.n_nodes * d + np.arange(self.n_edges)
        stretch = natural_node[self.edge_nodes[: self.n_real_edges]].reshape(-1, 2 * d)
        bend = natural_node[self.st_nodes].reshape(-1, 3 * d)
        if not self.planar:
            bend = np.hstack([bend, natural_edge[self.st_edges]])
        joints = [
            bend[self.joint_ptr[g] : self.joint_ptr[g + 1]].ravel()
            for g in range(len(self.joint_ptr) - 1)
        ]
        rows, cols = [], []
        dofs: np.ndarray
        for dofs in joints:  # a joint's stiffness couples all of its stencils
            rows.append(np.repeat(dofs, len(dofs)))
            cols.append(np.tile(dofs, len(dofs)))
        for dofs in (stretch, bend):
            if len(dofs):
                m = dofs.shape[1]
                rows.append(np.repeat(dofs, m, axis=1).ravel())
                cols.append(np.tile(dofs, (1, m)).ravel())
        rows.append(np.arange(n_dofs))
        cols.append(np.arange(n_dofs))
        r, c = np.concatenate(rows), np.concatenate(cols)
        new_index = _ordering(n_dofs, r.astype(np.int64), c.astype(np.int64))
        self.n_dofs = n_dofs
        self.node_dofs = new_index[natural_node]
        self.edge_dofs = new_index[natural_edge] if not self.planar else np.zeros(0, np.int64)
        self.stretch_dofs = new_index[stretch].astype(np.int64)
        self.bend_dofs = new_index[bend].astype(np.int64)
        self.half_width = int(np.max(np.abs(new_index[r] - new_index[c])))

    def _build_masses(self, network: RodNetwork) -> None:
        """Lumped masses: half of each edge's on each of its nodes, edge after edge."""
        node_mass = np.zeros(self.n_nodes)
        edge_inertia = np.zeros(self.n_edges)
        edge_mass = np.empty(self.n_real_edges)
        for rod, edges in zip(network.rods, self.rod_edges, strict=True):
            rho = rod.material.density
            edge_mass[edges] = rho * rod.section.area * self.rest_length[edges]
            edge_inertia[edges] = rho * rod.section.polar * self.rest_length[edges]
        # in the order of the edges, as node after node of each: the sums are those of a loop
        ends = self.edge_nodes[: self.n_real_edges].ravel()
        np.add.at(node_mass, ends, np.repeat(0.5 * edge_mass, 2))
        self.point_masses = dict(network.point_masses)
        for node, m in network.point_masses.items():
            node_mass[node] += m
        self.node_mass = node_mass
        self.mass = np.zeros(self.n_dofs)
        self.mass[self.node_dofs] = node_mass[:, None]
        if not self.planar:
            self.mass[self.edge_dofs] = edge_inertia
        self.gravity_vector = np.zeros(self.n_dofs)
        self.gravity_vector[self.node_dofs[:, -1]] = -self.gravity * node_mass

    def _build_fixed(self, network: RodNetwork) -> None:
        self.fixed = np.zeros(self.n_dofs, dtype=np.bool_)
        self._permanent = np.zeros(self.n_dofs, dtype=np.bool_)
        for ghost in self.ghost_nodes:
            self._permanent[self.node_dofs[ghost]] = True
        for clamp in network.clamps:
            rod = network.rods[clamp.rod]
            self._permanent[self.node_dofs[rod.nodes[0 if clamp.end == "start" else -1]]] = True
        if not self.planar:
            self._permanent[self.edge_dofs[self.ghost_edges]] = True
        for node in network.fixed_nodes:
            self._permanent[self.node_dofs[node]] = True
        for rod in network.rods:
            if not rod.bending and not self.planar:
                # a string without bending stiffness has no twist stiffness either
                self._permanent[self.edge_dofs[self.rod_edges[rod.index]]] = True
        self.fixed[:] = self._permanent
        self._build_supports(network)
        self._refresh_fixed()
        self._prescribed: dict[int, np.ndarray] = {}
        self._no_band = np.zeros((2, 2), order="F")
        self._no_load = np.zeros(self.n_dofs)
        self._no_moment_edges = np.zeros(0, dtype=np.int64)
        self._no_moment_values = np.zeros(0)
        free_mass = self.mass[~self.fixed]
        if np.any(free_mass <= 0.0):
            raise ValueError("every free degree of freedom needs a positive mass or inertia")

    def _build_supports(self, network: RodNetwork) -> None:
        """Group the node DOFs by support: a clamp's end node with its ghost node, else a node.

        A clamp's reaction is a force on its end node plus a couple between the two nodes (of
        size moment / edge length, which grows as the mesh is refined); their sum is the
        clamp's reaction force, the part that measures the loads it carries.
        """
        support = np.arange(self.n_nodes)
        for ghost, clamp in zip(self.ghost_nodes, network.clamps, strict=True):
            rod = network.rods[clamp.rod]
            support[ghost] = rod.nodes[0 if clamp.end == "start" else -1]
        self._dof_support = np.full(self.n_dofs, -1, dtype=np.int64)  # -1: a twist angle
        self._dof_support[self.node_dofs] = support[:, None] * self.dim + np.arange(self.dim)
        self._n_supports = self.n_nodes * self.dim
        self._support_sums = np.zeros(self._n_supports)  # scratch of the convergence test
        self._position_dofs = self.node_dofs.ravel()
        edge_k = self.axial_stiffness / self.rest_length
        bend = np.max(np.atleast_2d(self.bend_stiffness.T).T, axis=1, initial=0.0)
        stencil_k = bend / (self.voronoi * self.rest_edge_length[self.st_edges].min(axis=1) ** 2)
        # the stiffness (N/m) through which a rounding of the positions becomes a force
        self._round_off_stiffness = float(np.sqrt(edge_k @ edge_k + stencil_k @ stencil_k))
        self._mass_norm = float(np.linalg.norm(self.mass))

    def _refresh_fixed(self) -> None:
        self._fixed_dofs = np.flatnonzero(self.fixed)
        self._fixed_support = self._dof_support[self._fixed_dofs]
        self._free_dofs = np.flatnonzero(~self.fixed)

    @property
    def fixed_dofs(self) -> np.ndarray:
        """Indices of the DOFs held fixed now (clamps, pins, prescribed nodes), ascending."""
        return self._fixed_dofs

    def _make_rest_state(self) -> RodState:
        q = np.zeros(self.n_dofs)
        q[self.node_dofs] = self.x0
        angles = np.arctan2(self.t0[:, 1], self.t0[:, 0]) if self.planar else np.zeros(0)
        return RodState(
            time=0.0,
            q=q,
            v=np.zeros(self.n_dofs),
            tangents=self.t0[:, : self.dim].copy(),
            directors=self.u0.copy() if not self.planar else np.zeros((0, 3)),
            ref_twist=self.twist_bar.copy() if not self.planar else np.zeros(0),
            edge_angles=angles,
        )

    # ------------------------------------------------------------------ constraints
    def copy(self) -> Model:
        """A model sharing this one's network, DOFs and springs, with its own copy of the
        constraints and masses (what :meth:`holding`, :meth:`released` and
        :meth:`with_point_mass` change in the copies they return)."""
        new = copy.copy(self)
        for name in ("fixed", "node_mass", "mass", "gravity_vector"):
            setattr(new, name, getattr(self, name).copy())
        new._prescribed = dict(self._prescribed)
        new.point_masses = dict(self.point_masses)
        return new

    def rest_state(self) -> RodState:
        """The stress-free initial configuration at rest."""
        return self._rest_state.copy()

    def holding(self, state: RodState, node: int, position) -> Model:
        """A copy of this model with ``node`` held at ``position`` (m); sets the node's position
        in ``state`` and its velocity to zero there."""
        p = check_finite_array("position", position, (self.dim,))
        dofs = self.node_dofs[self._node(node)]
        state.q[dofs] = p
        state.v[dofs] = 0.0
        new = self.copy()
        new.fixed[dofs] = True
        new._refresh_fixed()
        new._prescribed[int(node)] = p
        return new

    def released(self, node: int) -> Model:
        """A copy of this model with a held ``node`` free again (the pull let go); clamps and
        pins stay."""
        dofs = self.node_dofs[self._node(node)]
        new = self.copy()
        new.fixed[dofs] = new._permanent[dofs]
        new._refresh_fixed()
        new._prescribed.pop(int(node), None)
        return new

    def with_point_mass(self, node: int, mass: float) -> Model:
        """A copy of this model with the point mass at ``node`` replaced (kg; 0 removes it),
        e.g. the structure once the bird has left."""
        node = self._node(node)
        check_nonnegative("mass", mass)
        new = self.copy()
        delta = mass - new.point_masses.get(node, 0.0)
        new.point_masses[node] = mass
        new.node_mass[node] += delta
        dofs = new.node_dofs[node]
        new.mass[dofs] = new.node_mass[node]
        new._mass_norm = float(np.linalg.norm(new.mass))
        new.gravity_vector[dofs[-1]] = -new.gravity * new.node_mass[node]
        return new

    @property
    def prescribed_nodes(self) -> dict[int, np.ndarray]:
        return dict(self._prescribed)

    def _node(self, node: int) -> int:
        if not 0 <= int(node) < self.n_nodes:
            raise ValueError(f"node must be a node id in [0, {self.n_nodes - 1}], got {node}")
        return int(node)

    # ------------------------------------------------------------------ loads
    def dead_load_vector(self, loads: Loads | None) -> np.ndarray:
        """Gravity plus the dead forces and torques of ``loads`` as a DOF vector (N, N m)."""
        f = self.gravity_vector.copy()
        if loads is None:
            return f
        for node, force in loads.forces.items():
            f[self.node_dofs[self._node(node)]] += check_finite_array("force", force, (self.dim,))
        if loads.torques and self.planar:
            raise ValueError("torques act on twist angles, which a planar model does not have")
        for edge, torque in loads.torques.items():
            f[self.edge_dofs[self._edge(edge)]] += float(torque)
        if loads.end_moments and not self.planar:
            raise ValueError("end_moments are in-plane moments: planar models only")
        return f

    def _edge(self, edge: int) -> int:
        if not 0 <= int(edge) < self.n_edges:
            raise ValueError(f"edge must be an edge id in [0, {self.n_edges - 1}], got {edge}")
        return int(edge)

    # ------------------------------------------------------------------ evaluation
    def new_jacobian(self) -> BandMatrix:
        # a 3-D Jacobian is symmetric only at its frames' source (the holonomy term vanishes)
        return BandMatrix(self.n_dofs, self.half_width, symmetric=self.planar)

    def assemble(
        self,
        y: np.ndarray,
        source: RodState,
        *,
        mass_coefficient: float = 0.0,
        y_tilde: np.ndarray | None = None,
        dead_load: np.ndarray | None = None,
        end_moments: dict[int, float] | None = None,
        jacobian: BandMatrix | None = None,
        constrain: bool = True,
    ) -> Evaluation:
        """Residual, potential and (optionally) Jacobian at coordinates ``y``.

        Frames are parallel transported from ``source``. ``mass_coefficient`` is ``c`` in
        ``c M (y - y_tilde)`` (1/s^2); ``dead_load`` defaults to gravity alone. With
        ``constrain=False`` the residual keeps its entries at fixed DOFs: there, at an equilibrium,
        they are the forces the supports exert.
        """
        dead = self.gravity_vector if dead_load is None else dead_load
        target = y if y_tilde is None else y_tilde
        want = jacobian is not None
        ab, off = (jacobian.ab, jacobian.offset) if want else (self._no_band, 0)
        if end_moments and not self.planar:
            raise ValueError("end_moments are in-plane moments: planar models only")
        system = (
            self.mass,
            float(mass_coefficient),
            target,
            dead,
            self._fixed_dofs,
            constrain,
            *self._moment_arrays(end_moments),
        )
        out = self.new_frames()
        r = np.empty(self.n_dofs)
        scalars = np.empty(4)
        reactions = np.empty(len(self._fixed_dofs))
        geometry = self.kernel_geometry()
        potential = assembly_kernel(geometry)(
            geometry,
            self.frames_of(source),
            system,
            y,
            want,
            ab,
            off,
            self.half_width,
            r,
            out,
            scalars,
            reactions,
        )
        if want:
            jacobian.factored = False
        inertia = float(np.sqrt(scalars[3]))
        return Evaluation(r, potential, jacobian, *out, scalars[:3], inertia, reactions)

    def kernel_geometry(self, at: np.ndarray | None = None) -> tuple:
        """The model's arrays in the order of :func:`physics.assembly.assembly_kernel`.

        ``at`` (DOF indices): only the edges, stencils and joints that touch those DOFs are
        summed, so that an assembly's residual is exact at them alone (its other entries and
        its energies are partial sums); None: all of them."""
        if at is None:
            terms = self._all_terms
        else:
            key = tuple(np.asarray(at).tolist())
            terms = self._terms.get(key)
            if terms is None:
                terms = self._terms[key] = self._terms_at(np.asarray(at, dtype=np.int64))
        return (
            self.node_dofs,
            self.edge_dofs,
            self.edge_nodes,
            self.rest_length,
            self.axial_stiffness,
            self.tension_only,
            self.neo_hookean,
            self.stretch_dofs,
            self.st_nodes,
            self.st_edges,
            self.st_signs,
            self.bend_k,
            self.twist_k,
            self.kappa_bar,
            self.twist_bar,
            self.bend_dofs,
            self.joint_ptr,
            self.joint_h,
            self.joint_h_ptr,
            *terms,
        )

    def _terms_at(self, dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The real edges, regular stencils and joints whose DOFs include one of ``dofs``."""
        touched = np.zeros(self.n_dofs, dtype=np.bool_)
        touched[dofs] = True
        bends = np.asarray(touched[self.bend_dofs].any(axis=1))
        joints = [
            g for g in range(len(self.joint_ptr) - 1)
            if bends[self.joint_ptr[g] : self.joint_ptr[g + 1]].any()
        ]  # fmt: skip
        return (
            np.flatnonzero(touched[self.stretch_dofs].any(axis=1)),
            np.flatnonzero(bends[: self.n_regular]),
            np.array(joints, dtype=np.int64),
        )

    def new_frames(self, rows: int | None = None) -> Frames:
        """Empty (tangents, directors, reference twists, edge angles) of this model's shape;
        with ``rows``, ``rows`` of each stacked along a first axis (one per time step)."""
        e = self.n_edges
        if rows is None:
            if self.planar:
                return np.empty((e, 2)), _NO_DIRECTORS, _NO_VALUES, np.empty(e)
            return np.empty((e, 3)), np.empty((e, 3)), np.empty(self.n_stencils), _NO_VALUES
        if self.planar:
            return (
                np.empty((rows, e, 2)),
                np.empty((rows, 0, 3)),
                np.empty((rows, 0)),
                np.empty((rows, e)),
            )
        return (
            np.empty((rows, e, 3)),
            np.empty((rows, e, 3)),
            np.empty((rows, self.n_stencils)),
            np.empty((rows, 0)),
        )

    @staticmethod
    def frames_of(state: RodState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A state's (tangents, directors, reference twists, edge angles)."""
        return state.tangents, state.directors, state.ref_twist, state.edge_angles

    def _moment_arrays(self, end_moments: dict[int, float] | None):
        if not end_moments:
            return self._no_moment_edges, self._no_moment_values
        edges = np.array([self._edge(e) for e in end_moments], dtype=np.int64)
        return edges, np.array([float(m) for m in end_moments.values()])

    # ------------------------------------------------------------------ read-out
    def positions(self, state: RodState, include_ghosts: bool = False) -> np.ndarray:
        """Node positions (n_nodes, 3) in metres; planar models give y = 0."""
        x = state.q[self.node_dofs]
        if self.planar:
            x = np.column_stack([x[:, 0], np.zeros(len(x)), x[:, 1]])
        return x if include_ghosts else x[: self.network.n_nodes]

    def velocities(self, state: RodState) -> np.ndarray:
        """Node velocities (n_nodes, 3) in m/s."""
        v = state.v[self.node_dofs]
        if self.planar:
            v = np.column_stack([v[:, 0], np.zeros(len(v)), v[:, 1]])
        return v[: self.network.n_nodes]

    def twist_angles(self, state: RodState) -> np.ndarray:
        """Edge twist angles theta (rad) of the real edges; empty for planar models."""
        if self.planar:
            return np.zeros(0)
        return state.q[self.edge_dofs[: self.n_real_edges]]

    def material_frames(self, state: RodState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tangent, m1 and m2 of every real edge (n_edges, 3 each) at ``state``."""
        if self.planar:
            t = np.column_stack(
                [state.tangents[:, 0], np.zeros(self.n_edges), state.tangents[:, 1]]
            )
            m1 = np.column_stack([-t[:, 2], np.zeros(self.n_edges), t[:, 0]])
            m2 = np.tile([0.0, -1.0, 0.0], (self.n_edges, 1))
        else:
            t = state.tangents
            m1 = np.empty_like(t)
            m2 = np.empty_like(t)
            frames.material_frames(t, state.directors, state.q[self.edge_dofs], m1, m2)
        n = self.n_real_edges
        return t[:n], m1[:n], m2[:n]

    def energies(self, state: RodState, loads: Loads | None = None) -> dict[str, float]:
        """Energies by kind (J) at ``state``: stretch, bend, twist (from an assembly at
        ``state``), gravity, kinetic and external (-f.x of ``loads``, gravity excluded)."""
        elastic = self.assemble(state.q, state, end_moments=None).elastic
        x = state.q[self.node_dofs]
        external = 0.0
        if loads is not None:
            f = self.dead_load_vector(loads) - self.gravity_vector
            external = -float(f @ state.q)
            for edge, moment in loads.end_moments.items():
                external -= moment * (state.edge_angles[edge] - self._rest_state.edge_angles[edge])
        return {
            "stretch": float(elastic[0]),
            "bend": float(elastic[1]),
            "twist": float(elastic[2]),
            "gravity": float(self.gravity * self.node_mass @ x[:, -1]),
            "kinetic": float(0.5 * self.mass @ (state.v * state.v)),
            "external": external,
        }

    def frames_at(self, q: np.ndarray, source: RodState, *, forces: bool = False) -> Evaluation:
        """Tangents, directors, reference twists and edge angles at ``q``, transported from
        ``source``; with ``forces`` also, in the same compiled pass, the residual ``grad E`` of
        the elastic forces alone (N, N m; no loads, no inertia, fixed DOFs kept), else an empty
        residual."""
        if forces:
            return self.assemble(q, source, dead_load=self._no_load, constrain=False)
        out = self.new_frames()
        geometry = self.kernel_geometry()
        frames_kernel(geometry)(geometry, self.frames_of(source), q, out)
        return Evaluation(_NO_VALUES, 0.0, None, *out)

    def rod_energies(self, state: RodState) -> np.ndarray:
        """Elastic energy (J) stored in each rod (network order): its edges' stretching, its
        stencils' bending and twisting, and its half-edges' share of every joint spring
        (:meth:`physics.joints.JointSprings.rod_shares`). They sum to the elastic energy."""
        x = state.q[self.node_dofs]
        out = np.zeros(len(self.network.rods))
        stretch = np.empty(self.n_real_edges)
        stretch_energies(
            x,
            self.edge_nodes,
            self.rest_length,
            self.axial_stiffness,
            self.tension_only,
            self.neo_hookean,
            stretch,
        )
        np.add.at(out, self.edge_rod[: self.n_real_edges], stretch)
        dw = self._stencil_changes(state)
        regular = dw[: self.n_regular]
        if self.planar:
            bend = 0.5 * self.bend_k[: self.n_regular] * regular**2
        else:
            bend = 0.5 * np.sum(self.bend_k[: self.n_regular] * regular[:, :2] ** 2, axis=1)
            bend += 0.5 * self.twist_k[: self.n_regular] * regular[:, 2] ** 2
        # a regular stencil lies in one rod (a clamp's ghost edge belongs to its rod)
        np.add.at(out, self.edge_rod[self.st_edges[: self.n_regular, 1]], bend)
        springs = self.joint_springs
        for g in range(len(springs.sizes)):
            changes = dw[self.joint_ptr[g] : self.joint_ptr[g + 1]].ravel()
            np.add.at(out, springs.rods[g], springs.rod_shares(g, changes))
        return out

    def _stencil_changes(self, state: RodState) -> np.ndarray:
        """Each stencil's measures minus their rest values: kappa (planar), or kappa1, kappa2
        and the twist (rows of 3)."""
        x = state.q[self.node_dofs]
        if self.planar:
            kappa = np.zeros(self.n_stencils)
            bending.planar_curvature(x, self.st_nodes, kappa)
            return kappa - self.kappa_bar
        theta = state.q[self.edge_dofs]
        m1, m2 = np.empty((self.n_edges, 3)), np.empty((self.n_edges, 3))
        frames.material_frames(state.tangents, state.directors, theta, m1, m2)
        kappa = np.zeros((self.n_stencils, 2))
        bending.material_curvatures(x, self.st_nodes, self.st_edges, self.st_signs, m1, m2, kappa)
        signs, edges = self.st_signs, self.st_edges
        tau = signs[:, 1] * theta[edges[:, 1]] - signs[:, 0] * theta[edges[:, 0]] + state.ref_twist
        return np.column_stack([kappa - self.kappa_bar, tau - self.twist_bar])

    def elastic_energy(self, state: RodState) -> float:
        e = self.energies(state)
        return e["stretch"] + e["bend"] + e["twist"]
