"""Parameter studies of the planar beam catapult (``catapult study beam``).

Each study writes a CSV (one row per launch, appended as soon as it is computed) and a PNG:

1. ``beam_range_vs_angle``: range against clamp angle on a grid, and the maximum-range clamp
   angle from a bounded Brent search, compared with the vacuum optimum launch angle;
2. ``beam_materials``: materials at the same geometry and pull;
3. ``beam_slenderness``: slenderness L/h at fixed thickness, the pull a fixed fraction of L;
4. ``beam_seed_numerics``: the seed paper's numerics against converged settings;
5. ``beam_bird_mass``: bird mass, which sets when the bird leaves the tip;
6. ``beam_hand_release``: the time over which the hand lets go.

A rerun reuses the rows already in the CSVs, so an interrupted study resumes where it stopped.
Units are SI (m, s, kg, J); angles are in degrees.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar

from agents.records import ResultsTable
from physics.extras import requires_extra
from physics.flight import vacuum_time_of_flight
from physics.scenes.beam import MAX_CLAMP_ANGLE_DEG, PRESETS, BeamCatapult, BeamParams
from studies.progress import ProgressBar

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PULL = 0.2  # m, the pull of every study but the slenderness study
PULL_FRACTION = 0.2  # pull / length in the slenderness study
SLENDERNESS_CLAMP_DEG = 0.0  # clamp angle of the slenderness study
UPRIGHT_DEG = 0.0  # clamp angle of the bird-mass and hand-release studies
OPTIMISER_XATOL_DEG = 0.01  # tolerance of the bounded Brent search on the clamp angle
MATERIALS = ("seed_steel", "aluminium", "titanium", "wood")

LAUNCH_COLUMNS = (
    "status",
    "range_m",
    "launch_angle_deg",
    "release_angle_deg",
    "release_time_s",
    "release_x_m",
    "release_z_m",
    "release_speed_m_s",
    "stored_energy_j",
    "bird_kinetic_energy_j",
    "efficiency",
    "launch_wall_time_s",
    "message",
)

Row = dict[str, float | str]


# ----------------------------------------------------------------------------- rows and tables
def launch_row(params: BeamParams, pull: float, clamp_deg: float) -> Row:
    """One launch (pull in m, clamp angle in degrees) as a row of ``LAUNCH_COLUMNS``.

    A launch that cannot fly (an action the scene refuses, no release, a failed solve, a
    separation below the ground) gives a row with status "failed" or "no_release", NaN numbers
    and the reason in ``message``.
    """
    try:
        r = BeamCatapult(params).launch(pull, np.radians(clamp_deg))
    except ValueError as exc:  # an action the scene refuses
        return _failed_row("failed", str(exc))
    if r.status != "ok":
        return _failed_row(r.status, r.message)
    velocity = np.asarray(r.release_velocity)
    return {
        "status": r.status,
        "range_m": r.range,
        "launch_angle_deg": r.launch_angle,
        "release_angle_deg": r.release_angle,
        "release_time_s": r.release_time,
        "release_x_m": r.release_position[0],
        "release_z_m": r.release_position[2],
        "release_speed_m_s": float(np.linalg.norm(velocity)),
        "stored_energy_j": r.stored_energy,
        "bird_kinetic_energy_j": r.bird_kinetic_energy,
        "efficiency": r.efficiency,
        "launch_wall_time_s": r.wall_time,
        "message": "; ".join(r.warnings),
    }


def _failed_row(status: str, message: str) -> Row:
    row: Row = dict.fromkeys(LAUNCH_COLUMNS, float("nan"))
    row.update(status=status, message=message)
    return row


def _value(cell: str) -> float | str:
    try:
        return float(cell)
    except ValueError:
        return cell


class PointTable(ResultsTable):
    """A study's CSV: a :class:`~agents.records.ResultsTable` keyed by some of its columns, whose
    points are computed when first asked for (a context manager).

    Rows already in the file are reused, so a rerun computes only the missing points; a row cut
    off mid-write by an interruption is dropped, a file with other columns refused, a second
    writer stopped (:class:`~agents.records.FileInUseError`). Each computed row advances
    ``bar``; :meth:`plan` announces the points still to compute.
    """

    def __init__(
        self, path: Path, key: Sequence[str], values: Sequence[str], bar: ProgressBar
    ) -> None:
        super().__init__(path, (*key, *values), key=key, what="study")
        self.bar = bar

    def plan(self, keys: Sequence[dict[str, float | str]]) -> None:
        """Announce to the bar the points of ``keys`` (each a key as for :meth:`row`) that are
        not in the file yet."""
        self.bar.expect(self.missing(keys))

    def row(self, compute: Callable[[], Row], **key: float | str) -> Row:
        """The row at ``key``: read from the file, or computed by ``compute()`` and appended."""
        found = self.get(key)
        if found is None:
            found = self.append({**key, **compute()})
            self.bar.advance(self.path.stem)
        return {c: _value(v) for c, v in found.items()}


def _column(rows: Sequence[Row], name: str) -> np.ndarray:
    return np.array([row[name] for row in rows], dtype=float)


def _pyplot() -> ModuleType:
    """matplotlib.pyplot on the non-interactive Agg backend."""
    with requires_extra("plot"):
        import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Figure, path: Path) -> None:
    """Write ``fig`` to ``path`` (PNG) and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)


# ----------------------------------------------------------------------------- vacuum ballistics
def vacuum_optimum_angle(speed: float, height: float, g: float) -> float:
    """Launch angle (deg) of the longest vacuum flight at ``speed`` (m/s) from ``height`` (m)."""
    return float(np.degrees(np.arctan(speed / np.sqrt(speed**2 + 2.0 * g * height))))


def vacuum_distance(speed: float, angle_deg: float, height: float, g: float) -> float:
    """Horizontal distance (m) of a vacuum flight launched at ``angle_deg`` from ``height``."""
    a = np.radians(angle_deg)
    vx, vz = speed * np.cos(a), speed * np.sin(a)
    return float(vx * vacuum_time_of_flight(vz, height, g))


# ----------------------------------------------------------------------------- 1. clamp angle
def study_angle(out: Path, quick: bool, bar: ProgressBar) -> dict:
    """Range against clamp angle (grid), and the maximum-range clamp angle (bounded Brent)."""
    params = PRESETS["default"]
    with PointTable(
        out / "beam_range_vs_angle.csv", ("clamp_angle_deg",), LAUNCH_COLUMNS, bar
    ) as table:

        def launch(deg: float) -> Row:
            return table.row(partial(launch_row, params, PULL, deg), clamp_angle_deg=deg)

        angles = [float(a) for a in np.linspace(0.0, MAX_CLAMP_ANGLE_DEG, 6 if quick else 17)]
        table.plan([{"clamp_angle_deg": a} for a in angles])
        grid = [launch(a) for a in angles]
        evaluations: list[Row] = []

        def negative_range(deg: float) -> float:
            table.plan([{"clamp_angle_deg": float(deg)}])  # the search's points come one by one
            row = launch(float(deg))
            evaluations.append(row)
            if row["status"] != "ok":
                raise RuntimeError(f"launch at {deg} deg failed: {row['message']}")
            return -float(row["range_m"])

        opt = minimize_scalar(
            negative_range,
            bounds=(0.0, MAX_CLAMP_ANGLE_DEG),
            method="bounded",
            options={"xatol": OPTIMISER_XATOL_DEG},
        )
        # Brent never evaluates the bounds themselves: a maximum on a bound is taken from there.
        candidates = [launch(float(opt.x)), launch(0.0), launch(MAX_CLAMP_ANGLE_DEG)]
        best = max((r for r in candidates if r["status"] == "ok"), key=lambda r: r["range_m"])
        summary = _angle_summary(grid, best, len(evaluations), params.gravity)
        summary["brent_clamp_angle_deg"] = float(opt.x)
        path = out / "beam_range_vs_angle.png"
        _plot_angle(grid, evaluations, best, summary, params.gravity, path)
        return summary


def _angle_summary(grid: list[Row], best: Row, n_evaluations: int, g: float) -> dict:
    frame = pd.DataFrame.from_records(grid)
    ok = frame[frame["status"] == "ok"]
    grid_best = ok.loc[ok["range_m"].idxmax()]
    speed, height = float(best["release_speed_m_s"]), float(best["release_z_m"])
    theta = vacuum_optimum_angle(speed, height, g)
    return {
        "pull_m": PULL,
        "optimum_clamp_angle_deg": best["clamp_angle_deg"],
        "optimum_range_m": best["range_m"],
        "optimum_launch_angle_deg": best["launch_angle_deg"],
        "optimum_release_angle_deg": best["release_angle_deg"],
        "optimum_release_speed_m_s": speed,
        "optimum_release_x_m": best["release_x_m"],
        "optimum_release_z_m": height,
        "optimum_flight_distance_m": best["range_m"] - best["release_x_m"],
        "optimiser_evaluations": n_evaluations,
        "grid_best_clamp_angle_deg": grid_best["clamp_angle_deg"],
        "grid_best_range_m": grid_best["range_m"],
        "vacuum_optimum_launch_angle_deg": theta,
        "vacuum_flight_distance_at_optimum_m": vacuum_distance(speed, theta, height, g),
        "failed_clamp_angles_deg": frame.loc[frame["status"] != "ok", "clamp_angle_deg"].tolist(),
    }


def _plot_angle(
    grid: list[Row], evaluations: list[Row], best: Row, summary: dict, g: float, path: Path
) -> None:
    plt = _pyplot()
    ok = [row for row in grid if row["status"] == "ok"]
    clamp, rng = _column(ok, "clamp_angle_deg"), _column(ok, "range_m")
    fig, (ax, ax_launch, ax_rel) = plt.subplots(1, 3, figsize=(15, 4.5))
    ax.plot(clamp, rng, "o-", label="grid")
    ev = [row for row in evaluations if row["status"] == "ok"]
    ax.plot(_column(ev, "clamp_angle_deg"), _column(ev, "range_m"), "k.", ms=4, label="Brent")
    ax.plot(best["clamp_angle_deg"], best["range_m"], "r*", ms=14, label="maximum range")
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set(xlabel="clamp angle from vertical (deg)", ylabel="range (m)")
    ax.set_title(f"range vs clamp angle, pull {PULL} m")
    ax.legend()

    launch = _column(ok, "launch_angle_deg")
    ax_launch.plot(launch, rng, "o-", label="catapult")
    speed, height = summary["optimum_release_speed_m_s"], summary["optimum_release_z_m"]
    angles = np.linspace(0.0, 90.0, 181)
    vacuum = [best["release_x_m"] + vacuum_distance(speed, a, height, g) for a in angles]
    ax_launch.plot(angles, vacuum, "--", label="vacuum, fixed release point and speed")
    theta = summary["vacuum_optimum_launch_angle_deg"]
    ax_launch.axvline(theta, color="C1", lw=0.8, label=f"vacuum optimum {theta:.1f} deg")
    ax_launch.plot(best["launch_angle_deg"], best["range_m"], "r*", ms=14, label="maximum range")
    ax_launch.axhline(0.0, color="grey", lw=0.8)
    ax_launch.set(xlabel="launch angle of the bird's velocity (deg)", ylabel="range (m)")
    ax_launch.set_title("range vs launch angle")
    ax_launch.legend(fontsize=8)

    ax_rel.plot(clamp, _column(ok, "release_speed_m_s"), "o-", label="release speed (m/s)")
    ax_rel.plot(clamp, _column(ok, "release_x_m"), "s-", label="release x (m)")
    ax_rel.plot(clamp, _column(ok, "release_z_m"), "^-", label="release height (m)")
    ax_rel.set(xlabel="clamp angle from vertical (deg)", ylabel="speed (m/s), position (m)")
    ax_rel.set_title("the release point and speed")
    ax_rel.legend()
    for a in (ax, ax_launch, ax_rel):
        a.grid(alpha=0.3)
    _save(fig, path)


# ----------------------------------------------------------------------------- 2. materials
def study_materials(out: Path, quick: bool, bar: ProgressBar) -> dict:
    """Range, release speed and efficiency against clamp angle for several materials."""
    with PointTable(
        out / "beam_materials.csv",
        ("material", "clamp_angle_deg"),
        ("youngs_modulus_pa", "density_kg_m3", "wave_speed_m_s", "beam_mass_kg", *LAUNCH_COLUMNS),
        bar,
    ) as table:
        angles = [0.0, 30.0] if quick else [float(a) for a in np.arange(0.0, 61.0, 10.0)]
        table.plan([{"material": n, "clamp_angle_deg": a} for n in MATERIALS for a in angles])
        rows = {name: [_material_row(table, name, a) for a in angles] for name in MATERIALS}
        _plot_materials(rows, out / "beam_materials.png")
        return {name: _material_summary(rs) for name, rs in rows.items()}


def _material_row(table: PointTable, name: str, clamp_deg: float) -> Row:
    params = PRESETS["default"].with_values(material=name)
    m = params.resolved_material

    def compute() -> Row:
        return {
            "youngs_modulus_pa": m.youngs_modulus,
            "density_kg_m3": m.density,
            "wave_speed_m_s": float(np.sqrt(m.youngs_modulus / m.density)),
            "beam_mass_kg": m.density * params.length * params.width * params.thickness,
            **launch_row(params, PULL, clamp_deg),
        }

    return table.row(compute, material=name, clamp_angle_deg=clamp_deg)


def _material_summary(rows: list[Row]) -> dict:
    frame = pd.DataFrame.from_records(rows)
    ok = frame[frame["status"] == "ok"]
    best = ok.loc[ok["range_m"].idxmax()]
    upright = rows[0]
    keys = ("youngs_modulus_pa", "density_kg_m3", "wave_speed_m_s", "beam_mass_kg")
    return {
        **{k: upright[k] for k in keys},
        "clamp_angle_deg": upright["clamp_angle_deg"],
        "range_m": upright["range_m"],
        "release_speed_m_s": upright["release_speed_m_s"],
        "release_time_s": upright["release_time_s"],
        "release_angle_deg": upright["release_angle_deg"],
        "stored_energy_j": upright["stored_energy_j"],
        "efficiency": upright["efficiency"],
        "best_grid_clamp_angle_deg": best["clamp_angle_deg"],
        "best_grid_range_m": best["range_m"],
    }


def _plot_materials(rows: dict[str, list[Row]], path: Path) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    panels = (
        ("range_m", 1.0, "range (m)"),
        ("release_speed_m_s", 1.0, "release speed (m/s)"),
        ("efficiency", 100.0, "efficiency: bird KE / stored energy (%)"),
    )
    for ax, (name, scale, label) in zip(axes, panels, strict=True):
        for material, rs in rows.items():
            ok = [row for row in rs if row["status"] == "ok"]
            ax.plot(_column(ok, "clamp_angle_deg"), scale * _column(ok, name), "o-", label=material)
        ax.set(xlabel="clamp angle from vertical (deg)", ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.0, color="grey", lw=0.8)
    axes[0].set_title(f"materials, 1 m x 30 mm x 3.5 mm, pull {PULL} m")
    axes[0].legend()
    _save(fig, path)


# ----------------------------------------------------------------------------- 3. slenderness
def study_slenderness(out: Path, quick: bool, bar: ProgressBar) -> dict:
    """Range, release speed and efficiency against L/h at fixed thickness, pull 0.2 L.

    The time step and the hand's release time scale with the first bending period (as L^2,
    relative to the 1 m default), so every length is resolved alike; a second series keeps the
    hand's release time at the default (``BeamParams.release_duration``) to show how much that
    choice matters.
    """
    with PointTable(
        out / "beam_slenderness.csv",
        ("hand_release", "slenderness"),
        ("length_m", "pull_m", "dt_s", "release_duration_s", *LAUNCH_COLUMNS),
        bar,
    ) as table:
        full = [float(r) for r in np.arange(100.0, 501.0, 50.0)]
        ratios = [100.0, 300.0, 500.0] if quick else full
        hands = ("scaled", "fixed")
        table.plan([{"hand_release": h, "slenderness": r} for h in hands for r in ratios])
        rows = {hand: [_slender_row(table, hand, r) for r in ratios] for hand in hands}
        _plot_slenderness(rows, out / "beam_slenderness.png")
        keys = ("length_m", "range_m", "release_speed_m_s", "efficiency", "release_time_s")
        return {
            hand: {float(row["slenderness"]): {k: row[k] for k in keys} for row in rs}
            for hand, rs in rows.items()
        }


def _slender_row(table: PointTable, hand: str, ratio: float) -> Row:
    base = PRESETS["default"]
    length = ratio * base.thickness
    scale = (length / base.length) ** 2
    release = base.release_duration * (scale if hand == "scaled" else 1.0)
    params = base.with_values(length=length, dt=base.dt * scale, release_duration=release)
    pull = PULL_FRACTION * length

    def compute() -> Row:
        return {
            "length_m": length,
            "pull_m": pull,
            "dt_s": params.dt,
            "release_duration_s": release,
            **launch_row(params, pull, SLENDERNESS_CLAMP_DEG),
        }

    return table.row(compute, hand_release=hand, slenderness=ratio)


def _plot_slenderness(rows: dict[str, list[Row]], path: Path) -> None:
    plt = _pyplot()
    ms = 1e3 * PRESETS["default"].release_duration
    labels = {"scaled": f"hand release {ms:g} ms x (L / 1 m)^2", "fixed": f"hand release {ms:g} ms"}
    panels = (
        ("range_m", 1.0, "range (m)"),
        ("release_speed_m_s", 1.0, "release speed (m/s)"),
        ("efficiency", 100.0, "efficiency: bird KE / stored energy (%)"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, (name, scale, label) in zip(axes, panels, strict=True):
        for hand, rs in rows.items():
            ok = [row for row in rs if row["status"] == "ok"]
            ax.plot(_column(ok, "slenderness"), scale * _column(ok, name), "o-", label=labels[hand])
        ax.set(xlabel="slenderness L / h (h = 3.5 mm)", ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.0, color="grey", lw=0.8)
    axes[0].set_title(f"pull {PULL_FRACTION} L, clamp angle {SLENDERNESS_CLAMP_DEG:g} deg")
    axes[0].legend()
    _save(fig, path)


# ----------------------------------------------------------------------------- 4. numerics
def numerics_settings() -> dict[str, BeamParams]:
    """The seed's numerics, the default, and a reference with dt / 4 and half the edge length."""
    default = PRESETS["default"]
    reference = default.with_values(dt=default.dt / 4, n_nodes=2 * (default.n_nodes - 1) + 1)
    return {"seed": PRESETS["seed"], "default": default, "reference": reference}


def study_numerics(out: Path, quick: bool, bar: ProgressBar) -> dict:
    """Range, release time and speed with the seed's numerics and with converged settings."""
    settings = numerics_settings()
    with PointTable(
        out / "beam_seed_numerics.csv",
        ("setting", "clamp_angle_deg"),
        ("scheme", "dt_s", "n_nodes", *LAUNCH_COLUMNS),
        bar,
    ) as table:
        angles = [0.0, 40.0] if quick else [0.0, 20.0, 40.0, 60.0]
        table.plan([{"setting": n, "clamp_angle_deg": a} for n in settings for a in angles])
        rows = {
            name: [_numerics_row(table, name, p, a) for a in angles] for name, p in settings.items()
        }
        _plot_numerics(rows, out / "beam_seed_numerics.png")
        return {float(a): _numerics_summary(rows, k) for k, a in enumerate(angles)}


def _numerics_row(table: PointTable, name: str, params: BeamParams, clamp_deg: float) -> Row:
    def compute() -> Row:
        return {
            "scheme": params.scheme,
            "dt_s": params.dt,
            "n_nodes": params.n_nodes,
            **launch_row(params, PULL, clamp_deg),
        }

    return table.row(compute, setting=name, clamp_angle_deg=clamp_deg)


def _numerics_summary(rows: dict[str, list[Row]], k: int) -> dict:
    frame = pd.DataFrame.from_records([rs[k] for rs in rows.values()], index=list(rows))
    reference = frame.at["reference", "range_m"]
    frame["range_error_m"] = frame["range_m"] - reference
    frame["range_error_pct"] = 100.0 * frame["range_error_m"] / abs(reference)
    keys = ["range_m", "release_time_s", "release_speed_m_s", "efficiency", "range_error_m"]
    return frame[[*keys, "range_error_pct"]].to_dict(orient="index")


def _plot_numerics(rows: dict[str, list[Row]], path: Path) -> None:
    plt = _pyplot()
    settings = numerics_settings()
    panels = (
        ("range_m", 1.0, "range (m)"),
        ("release_time_s", 1e3, "release time after letting go (ms)"),
        ("release_speed_m_s", 1.0, "release speed (m/s)"),
    )
    styles = {"seed": "o-", "default": "s-", "reference": "x--"}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, (name, scale, label) in zip(axes, panels, strict=True):
        for setting, rs in rows.items():
            p = settings[setting]
            tag = f"{setting}: {p.scheme}, dt {p.dt:g} s, {p.n_nodes} nodes"
            x, y = _column(rs, "clamp_angle_deg"), scale * _column(rs, name)
            ax.plot(x, y, styles[setting], ms=8, label=tag)
        ax.set(xlabel="clamp angle from vertical (deg)", ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.0, color="grey", lw=0.8)
    axes[0].set_title(f"seed numerics vs converged, pull {PULL} m")
    axes[0].legend(fontsize=8)
    _save(fig, path)


# ----------------------------------------------------------------------------- 5. bird mass
def study_bird_mass(out: Path, quick: bool, bar: ProgressBar) -> dict:
    """Release angle, efficiency and range against the bird's mass (clamp upright, pull 0.2 m)."""
    with PointTable(out / "beam_bird_mass.csv", ("bird_mass_kg",), LAUNCH_COLUMNS, bar) as table:
        masses = [0.01, 0.1] if quick else [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5]
        table.plan([{"bird_mass_kg": m} for m in masses])
        base = PRESETS["default"]
        rows = [
            table.row(
                partial(launch_row, base.with_values(bird_mass=m), PULL, UPRIGHT_DEG),
                bird_mass_kg=m,
            )
            for m in masses
        ]
        _plot_bird_mass(rows, out / "beam_bird_mass.png")
        keys = ("range_m", "release_angle_deg", "release_time_s", "release_speed_m_s", "efficiency")
        return {float(row["bird_mass_kg"]): {k: row[k] for k in keys} for row in rows}


def _plot_bird_mass(rows: list[Row], path: Path) -> None:
    plt = _pyplot()
    ok = [row for row in rows if row["status"] == "ok"]
    mass = _column(ok, "bird_mass_kg")
    panels = (
        ("release_angle_deg", 1.0, "beam's last edge at release (deg, 90 = straight)"),
        ("efficiency", 100.0, "efficiency: bird KE / stored energy (%)"),
        ("range_m", 1.0, "range (m)"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, (name, scale, label) in zip(axes, panels, strict=True):
        ax.semilogx(mass, scale * _column(ok, name), "o-")
        ax.set(xlabel="bird mass (kg)", ylabel=label)
        ax.grid(alpha=0.3, which="both")
    axes[0].axhline(90.0, color="grey", lw=0.8)
    axes[0].set_title(f"steel beam 0.79 kg, upright, pull {PULL} m")
    _save(fig, path)


# ----------------------------------------------------------------------------- 6. hand release
def study_hand_release(out: Path, quick: bool, bar: ProgressBar) -> dict:
    """Release time, speed and range against the time over which the hand lets go (s)."""
    with PointTable(
        out / "beam_hand_release.csv", ("release_duration_s",), LAUNCH_COLUMNS, bar
    ) as table:
        full = (1, 2, 3, 4, 4.5, 5, 6, 8, 12, 16, 18, 19, 20, 25, 30, 40, 60, 100)
        ms = [4.0, 5.0] if quick else [float(t) for t in full]
        table.plan([{"release_duration_s": 1e-3 * t} for t in ms])
        base = PRESETS["default"]
        rows = [
            table.row(
                partial(launch_row, base.with_values(release_duration=1e-3 * t), PULL, UPRIGHT_DEG),
                release_duration_s=1e-3 * t,
            )
            for t in ms
        ]
        _plot_hand_release(rows, base.release_duration, out / "beam_hand_release.png")
        keys = ("range_m", "release_time_s", "release_speed_m_s", "efficiency", "release_angle_deg")
        return {float(row["release_duration_s"]): {k: row[k] for k in keys} for row in rows}


def _plot_hand_release(rows: list[Row], default: float, path: Path) -> None:
    plt = _pyplot()
    ok = [row for row in rows if row["status"] == "ok"]
    hand = 1e3 * _column(ok, "release_duration_s")
    panels = (
        ("release_time_s", 1e3, "release time after letting go (ms)"),
        ("efficiency", 100.0, "efficiency: bird KE / stored energy (%)"),
        ("range_m", 1.0, "range (m)"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, (name, scale, label) in zip(axes, panels, strict=True):
        ax.semilogx(hand, scale * _column(ok, name), "o-")
        ax.axvline(1e3 * default, color="grey", lw=0.8, ls="--", label="default")
        ax.set(xlabel="time for the hand's force to fall to zero (ms)", ylabel=label)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_title(f"1 m steel beam, 10 g bird, upright, pull {PULL} m")
    axes[0].legend()
    _save(fig, path)


# ----------------------------------------------------------------------------- driver
STUDIES: dict[str, Callable[[Path, bool], dict]] = {
    "angle": study_angle,
    "materials": study_materials,
    "slenderness": study_slenderness,
    "numerics": study_numerics,
    "bird_mass": study_bird_mass,
    "hand_release": study_hand_release,
}


def run_beam_study(out_dir: str | Path, quick: bool = False, progress: bool = False) -> dict:
    """Run every beam study into ``out_dir`` (CSV and PNG files) and return the key numbers.

    ``quick`` uses a few points per study (seconds, for tests). Points already in the CSVs are
    reused. The summary holds each study's numbers (SI units, angles in degrees), the wall time
    of each study and of the whole run (s), how many launches this run computed and the files
    written (also saved, as JSON, to ``beam_summary.json``). ``progress`` draws a bar of the
    launches on stderr.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows_before = _csv_rows(out)
    started = time.perf_counter()
    summary: dict = {"quick": quick, "wall_time_s": {}}
    with ProgressBar("beam study", "launch", enabled=progress) as bar:
        for name, study in STUDIES.items():
            t0 = time.perf_counter()
            summary[name] = study(out, quick, bar)
            summary["wall_time_s"][name] = time.perf_counter() - t0
    summary["wall_time_s"]["total"] = time.perf_counter() - started
    summary["launches_computed"] = _csv_rows(out) - rows_before
    summary_file = out / "beam_summary.json"
    files = {*out.glob("beam_*.csv"), *out.glob("beam_*.png")}
    summary["files"] = [*sorted(str(f) for f in files), str(summary_file)]
    summary_file.write_text(json.dumps(summary, indent=2, default=float) + "\n")
    return summary


def summary_lines(summary: dict) -> list[str]:
    """A few lines a person reads: each study's headline, the launches, time and files."""
    angle = summary["angle"]
    lines = [
        f"beam study{' (quick grids)' if summary['quick'] else ''}:",
        f"  angle: longest range {angle['optimum_range_m']:.3g} m at a clamp angle of "
        f"{angle['optimum_clamp_angle_deg']:.3g} deg (launch angle "
        f"{angle['optimum_launch_angle_deg']:.3g} deg)",
    ]
    name, best = max(summary["materials"].items(), key=lambda kv: kv[1]["best_grid_range_m"])
    lines.append(
        f"  materials: longest range {best['best_grid_range_m']:.3g} m with {name} at "
        f"{best['best_grid_clamp_angle_deg']:.3g} deg"
    )
    for name in ("slenderness", "numerics", "bird_mass", "hand_release"):
        lines.append(f"  {name}: {_points(summary[name])} points")
    wall = summary["wall_time_s"]["total"]
    lines.append(f"{summary['launches_computed']} launches computed now, {wall:.0f} s")
    lines.append("files written:")
    return lines + [f"  {f}" for f in summary["files"]]


def _points(part: dict) -> int:
    """Points of a study's summary (nested one level for the series of a study)."""
    first = next(iter(part.values()), {})
    nested = isinstance(first, dict) and all(isinstance(v, dict) for v in first.values())
    return sum(len(v) for v in part.values()) if nested else len(part)


def _csv_rows(out: Path) -> int:
    """Complete data rows in the studies' CSV files (``beam_*.csv``) in ``out``."""
    return sum(f.read_text().count("\n") - 1 for f in out.glob("beam_*.csv"))
