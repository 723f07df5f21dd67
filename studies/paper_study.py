"""The seed paper's parametric studies of the Y catapult (``catapult study paper``).

Each study is a resumable sweep (:func:`studies.sweep.run_sweep`) written to a CSV, plotted
to a PNG beside the seed's published fit:

1. ``fig6_7_moduli``: range on a log grid of frame modulus E_c and string modulus E_s, for bird
   masses 0.1 and 0.6 kg (heat maps);
2. ``fig8_pull``: range against pull at 45 degrees; the pull that hits each of a few target
   ranges is interpolated and fitted by a line, beside the seed's delta = 0.0091 R + 0.0527;
3. ``fig9_height``: range against catapult height h_c, stem and arms scaled together (one
   sweep per height, gathered into one CSV);
4. ``fig10_y_angle``: range against the Y-angle alpha from 20 to 150 degrees, status per point;
5. ``fig11_frame_radius``: range against the frame's outer radius r_c (inner radius fixed);
6. ``fig12_string_radius``: range against the string radius r_s.

Grids are centred on the chosen preset (``paper``: Table I; ``realistic``: a garden catapult).
Files are ``paper_*`` for the paper preset and ``paper_realistic_*`` for the realistic one. A
rerun skips every launch already in the CSVs. Units are SI (m, kg, Pa, J); angles in degrees.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from agents import records
from physics.scenes.ycatapult import PAPER_ACTION, PRESETS, YParams
from studies.beam_study import _pyplot, _save
from studies.progress import ProgressBar
from studies.sweep import SweepSpec, run_sweep

PULL_ANGLE_DEG = math.degrees(PAPER_ACTION["angle"])  # 45 deg, Table I
BIRD_MASSES = (0.1, 0.6)  # kg, Figs. 6 and 7
N_TARGETS = 5  # target ranges of the Fig. 8 inversion
# The seed's fits, (slope, intercept): delta (m) = a R + b; R (m) = a x + b otherwise.
SEED_FITS: dict[str, tuple[float, float]] = {
    "fig8_pull": (0.0091, 0.0527),
    "fig9_height": (-31.63, 52.97),
    "fig11_frame_radius": (11058.0, 37.26),
    "fig12_string_radius": (1655.9, 1.88),
}

Row = dict[str, str]


class Context:
    """Where a study writes (``out``, file ``prefix``), its preset and grid size, and the count
    of launches it has computed."""

    def __init__(self, out: Path, preset: str, quick: bool, bar: ProgressBar | None = None) -> None:
        self.out, self.preset, self.quick = out, preset, quick
        self.base: YParams = PRESETS[preset]
        self.prefix = "paper_" if preset == "paper" else f"paper_{preset}_"
        self.computed = 0
        self.bar = bar or ProgressBar("paper study", "launch", enabled=False)
        self.written: list[Path] = []

    def path(self, name: str, suffix: str) -> Path:
        """``out / prefix + name + suffix``."""
        return self.out / f"{self.prefix}{name}{suffix}"

    def sweep(self, out: Path, vary: dict, **overrides: float) -> list[Row]:
        """Run (or resume) a sweep of the preset at Table I's action; return its CSV rows."""
        spec = SweepSpec(
            scene="y",
            preset=self.preset,
            overrides=overrides,
            actions={"angle": PULL_ANGLE_DEG},
            vary=vary,
        )
        summary = run_sweep(spec, out, workers=None, progress=self.bar)
        self.computed += summary.computed
        return read_rows(out)


def read_rows(path: Path) -> list[Row]:
    """The rows of a sweep CSV as dicts of cells."""
    return records.read_rows(path)


def ok_rows(rows: Sequence[Row]) -> list[Row]:
    """The rows whose launch has status "ok"."""
    return [row for row in rows if row["status"] == "ok"]


def column(rows: Sequence[Row], name: str) -> np.ndarray:
    """A column of rows as floats (empty cells are NaN)."""
    return np.array([float(row[name]) if row[name] else math.nan for row in rows])


def linear_fit(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Least-squares line ``y = slope x + intercept``; NaN with fewer than two points."""
    if len(x) < 2:
        return {"slope": math.nan, "intercept": math.nan}
    slope, intercept = np.polyfit(x, y, 1)
    return {"slope": float(slope), "intercept": float(intercept)}


def fit_summary(name: str, fit: dict[str, float], rows: Sequence[Row]) -> dict:
    """Our fit beside the seed's, with the count of launches by status."""
    seed = SEED_FITS.get(name)
    counts = pd.Series([row["status"] for row in rows], dtype=object).value_counts(sort=False)
    statuses = {str(k): int(v) for k, v in counts.items()}
    extra = {"seed_slope": seed[0], "seed_intercept": seed[1]} if seed else {}
    return {**fit, **extra, "statuses": statuses}


# ----------------------------------------------------------------------------- plots
def _plot_line(
    rows: Sequence[Row],
    x_name: str,
    x_scale: float,
    x_label: str,
    name: str,
    path: Path,
    title: str,
    fit_line: bool = True,
) -> dict[str, float]:
    """Range (m) against one input (SI, plotted times ``x_scale``), our linear fit (unless not
    ``fit_line``) and the seed's line; return our fit in SI units."""
    plt = _pyplot()
    ok = sorted(ok_rows(rows), key=lambda row: float(row[x_name]))
    x, r = column(ok, x_name), column(ok, "range")
    fit = linear_fit(x, r) if fit_line else linear_fit(x[:0], r[:0])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(x_scale * x, r, "o-" if not fit_line else "o", label="simulated")
    grid = np.linspace(*_span(column(rows, x_name)), 50)
    if fit_line and len(ok) >= 2:
        ours = f"our fit R = {fit['slope']:.4g} x + {fit['intercept']:.4g}"
        ax.plot(x_scale * grid, fit["slope"] * grid + fit["intercept"], "-", label=ours)
    if name in SEED_FITS:
        a, b = SEED_FITS[name]
        ax.plot(x_scale * grid, a * grid + b, "--", label=f"seed R = {a:g} x + {b:g}")
    _mark_failures(ax, rows, x_name, x_scale)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set(xlabel=x_label, ylabel="range (m)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)
    return fit


def _span(x: np.ndarray) -> tuple[float, float]:
    return float(np.nanmin(x)), float(np.nanmax(x))


def _mark_failures(ax, rows: Sequence[Row], x_name: str, x_scale: float) -> None:
    """Grey crosses on the zero line where a launch failed, labelled with its status."""
    bad = [row for row in rows if row["status"] != "ok"]
    for row in bad:
        ax.annotate(row["status"], (x_scale * float(row[x_name]), 0.0), fontsize=7, rotation=90)
    if bad:
        ax.plot(x_scale * column(bad, x_name), np.zeros(len(bad)), "kx", label="not ok")


# ----------------------------------------------------------------------------- Figs. 6-7
def study_moduli(ctx: Context) -> dict:
    """Range on a log grid of E_c and E_s (Pa) around the preset, for two bird masses (kg)."""
    n, span = (2, 10.0) if ctx.quick else (6, 10.0)
    b = ctx.base
    vary = {
        "bird_mass": list(BIRD_MASSES),
        "frame_youngs_modulus": _log_grid(b.frame_youngs_modulus, span, n),
        "string_youngs_modulus": _log_grid(b.string_youngs_modulus, span, n),
    }
    rows = ctx.sweep(ctx.path("fig6_7_moduli", ".csv"), vary)
    _plot_moduli(rows, vary, ctx.path("fig6_7_moduli", ".png"), ctx.preset)
    ok = records.cells_frame(ok_rows(rows), list(rows[0]))
    by_mass = ok.groupby("bird_mass")["range"]
    best = ok.loc[by_mass.idxmax()].set_index("bird_mass")  # the longest range of each mass
    lowest = by_mass.min()
    summary: dict = {}
    for m in BIRD_MASSES:
        found = m in best.index
        summary[m] = {
            "max_range_m": float(best.at[m, "range"]) if found else math.nan,
            "at_E_c_pa": float(best.at[m, "frame_youngs_modulus"]) if found else math.nan,
            "at_E_s_pa": float(best.at[m, "string_youngs_modulus"]) if found else math.nan,
            "min_range_m": float(lowest[m]) if found else math.nan,
        }
    return summary


def _log_grid(centre: float, span: float, n: int) -> list[float]:
    """``n`` log-spaced values from ``centre / span`` to ``centre * span``."""
    return np.geomspace(centre / span, centre * span, n).tolist()


def _plot_moduli(rows: Sequence[Row], vary: dict, path: Path, preset: str) -> None:
    plt = _pyplot()
    e_c = np.array(vary["frame_youngs_modulus"])
    e_s = np.array(vary["string_youngs_modulus"])
    fig, axes = plt.subplots(1, len(BIRD_MASSES), figsize=(13, 5))
    for ax, m in zip(axes, BIRD_MASSES, strict=True):
        grid = np.full((len(e_s), len(e_c)), np.nan)
        for row in ok_rows(rows):
            if float(row["bird_mass"]) == m:
                i = int(np.argmin(abs(e_s - float(row["string_youngs_modulus"]))))
                j = int(np.argmin(abs(e_c - float(row["frame_youngs_modulus"]))))
                grid[i, j] = float(row["range"])
        mesh = ax.pcolormesh(e_c / 1e9, e_s / 1e6, grid, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label="range (m)")
        ax.set(xscale="log", yscale="log", xlabel="frame modulus E_c (GPa)")
        ax.set(ylabel="string modulus E_s (MPa)", title=f"{preset} preset, bird {m} kg")
    _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 8
def study_pull(ctx: Context) -> dict:
    """Range against pull (m) at 45 degrees; the pull for each target range (m), fitted."""
    longest = min(ctx.base.catapult_height, 0.999 * ctx.base.tip_height / math.sin(math.pi / 4))
    n = 3 if ctx.quick else 12
    pulls = np.linspace(0.05 * longest, 0.8 * longest, n).tolist()
    rows = ctx.sweep(ctx.path("fig8_pull", ".csv"), {"pull": pulls})
    ok = sorted(ok_rows(rows), key=lambda row: float(row["pull"]))
    targets, needed = invert_range(column(ok, "pull"), column(ok, "range"), N_TARGETS)
    fit = linear_fit(targets, needed)
    _plot_pull(ok, targets, needed, fit, ctx.path("fig8_pull", ".png"), ctx.preset)
    summary = fit_summary("fig8_pull", fit, rows)
    summary["targets_m"] = targets.tolist()
    summary["pulls_m"] = needed.tolist()
    return summary


def invert_range(pull: np.ndarray, rng: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` target ranges (m) spread over the monotonic run of range(pull) from the shortest
    pull (rising or falling), and the pull (m) that hits each, by linear interpolation."""
    steps = np.sign(np.diff(rng))
    if len(steps) == 0 or steps[0] == 0.0:
        return np.array([]), np.array([])
    stop = len(rng) if (steps == steps[0]).all() else int(np.argmin(steps == steps[0])) + 1
    order = np.argsort(rng[:stop])
    p, r = pull[:stop][order], rng[:stop][order]
    targets = np.linspace(r[0], r[-1], n + 2)[1:-1]
    return targets, np.interp(targets, r, p)


def _plot_pull(
    ok: Sequence[Row],
    targets: np.ndarray,
    needed: np.ndarray,
    fit: dict[str, float],
    path: Path,
    preset: str,
) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(column(ok, "range"), column(ok, "pull"), "o-", ms=4, label="simulated sweep")
    ax.plot(targets, needed, "s", label="pull for each target")
    if len(targets) >= 2:
        r = np.linspace(*_span(column(ok, "range")), 50)
        label = f"our fit d = {fit['slope']:.4g} R + {fit['intercept']:.4g}"
        ax.plot(r, fit["slope"] * r + fit["intercept"], "-", label=label)
        a, b = SEED_FITS["fig8_pull"]
        ax.plot(r, a * r + b, "--", label=f"seed delta = {a:g} R + {b:g}")
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set(xlabel="range R (m)", ylabel="pull d (m) at 45 deg")
    ax.set_title(f"{preset} preset: pull needed for a target range")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 9
def study_height(ctx: Context) -> dict:
    """Range against catapult height h_c (m), stem and arm lengths scaled together."""
    scales = [0.6, 1.4] if ctx.quick else np.linspace(0.6, 1.6, 6).round(3).tolist()
    b = ctx.base
    rows: list[Row] = []
    for s in scales:
        stem, arm = s * b.stem_length, s * b.arm_length
        sub = ctx.out / f"{ctx.prefix}fig9_height_runs" / f"scale_{s:g}.csv"
        for row in ctx.sweep(sub, {"stem_length": [stem]}, arm_length=arm):
            rows.append({"catapult_height": repr(stem + arm), "arm_length": repr(arm), **row})
    _write_rows(rows, ctx.path("fig9_height", ".csv"))
    fit = _plot_line(
        rows,
        "catapult_height",
        1.0,
        "catapult height h_c = stem + arm (m)",
        "fig9_height",
        ctx.path("fig9_height", ".png"),
        f"{ctx.preset} preset: range vs height, pull {PAPER_ACTION['pull']} m at 45 deg",
    )
    return fit_summary("fig9_height", fit, rows)


def _write_rows(rows: Sequence[Row], path: Path) -> None:
    """Rows (same keys) to a CSV, replacing it: the gathered copy of per-height sweeps."""
    pd.DataFrame.from_records(list(rows)).to_csv(path, index=False, lineterminator="\n")


# ----------------------------------------------------------------------------- Figs. 10-12
def study_y_angle(ctx: Context) -> dict:
    """Range against the Y-angle alpha, 20 to 150 degrees; failures stay as rows."""
    degrees = [20.0, 150.0] if ctx.quick else [float(a) for a in range(20, 151, 10)]
    vary = {"y_angle": [math.radians(a) for a in degrees]}
    rows = ctx.sweep(ctx.path("fig10_y_angle", ".csv"), vary)
    fit = _plot_line(
        rows,
        "y_angle",
        math.degrees(1.0),
        "Y-angle alpha between the arms (deg)",
        "fig10_y_angle",
        ctx.path("fig10_y_angle", ".png"),
        f"{ctx.preset}: range vs Y-angle (the seed diverged < 30 and > 110 deg)",
        fit_line=False,
    )
    summary = fit_summary("fig10_y_angle", fit, rows)
    summary["range_by_deg"] = {
        round(math.degrees(float(row["y_angle"])), 6): float(row["range"]) for row in ok_rows(rows)
    }
    summary["status_by_deg"] = {
        round(math.degrees(float(row["y_angle"])), 6): row["status"] for row in rows
    }
    return summary


def study_frame_radius(ctx: Context) -> dict:
    """Range against the frame's outer radius r_c (m), inner radius fixed, from 4 mm up."""
    b = ctx.base
    lo = max(0.004, b.frame_r_in + 1e-3)
    n = 2 if ctx.quick else 7
    radii = np.linspace(lo, 2.5 * b.frame_r_out, n).tolist()
    rows = ctx.sweep(ctx.path("fig11_frame_radius", ".csv"), {"frame_r_out": radii})
    fit = _plot_line(
        rows,
        "frame_r_out",
        1e3,
        f"frame outer radius r_c (mm), inner radius {1e3 * b.frame_r_in:g} mm",
        "fig11_frame_radius",
        ctx.path("fig11_frame_radius", ".png"),
        f"{ctx.preset} preset: range vs frame radius",
    )
    return fit_summary("fig11_frame_radius", fit, rows)


def study_string_radius(ctx: Context) -> dict:
    """Range against the string radius r_s (m), 0.25 to 2 times the preset's."""
    n = 2 if ctx.quick else 7
    radii = (ctx.base.string_radius * np.linspace(0.25, 2.0, n)).tolist()
    rows = ctx.sweep(ctx.path("fig12_string_radius", ".csv"), {"string_radius": radii})
    fit = _plot_line(
        rows,
        "string_radius",
        1e3,
        "string radius r_s (mm)",
        "fig12_string_radius",
        ctx.path("fig12_string_radius", ".png"),
        f"{ctx.preset} preset: range vs string radius",
    )
    return fit_summary("fig12_string_radius", fit, rows)


# ----------------------------------------------------------------------------- driver
STUDIES: dict[str, Callable[[Context], dict]] = {
    "fig6_7_moduli": study_moduli,
    "fig8_pull": study_pull,
    "fig9_height": study_height,
    "fig10_y_angle": study_y_angle,
    "fig11_frame_radius": study_frame_radius,
    "fig12_string_radius": study_string_radius,
}


def run_paper_study(
    out_dir: str | Path, quick: bool = False, preset: str = "paper", progress: bool = False
) -> dict:
    """Run every study of the seed's section III into ``out_dir`` and return the key numbers.

    ``quick`` uses two or three points per axis (seconds, for tests); a quick and a full run
    need different folders. The summary holds each study's fit (SI units) beside the seed's,
    the wall time of each study and of the whole run (s), the launches this run computed and
    the files written (also saved, as JSON, to ``paper_summary.json`` or
    ``paper_{preset}_summary.json``). ``progress`` draws a bar of the launches on stderr (its
    total grows as each study's sweeps are planned).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with ProgressBar("paper study", "launch", enabled=progress) as bar:
        ctx = Context(out, preset, quick, bar)
        started = time.perf_counter()
        summary: dict = {"preset": preset, "quick": quick, "wall_time_s": {}}
        for name, study in STUDIES.items():
            t0 = time.perf_counter()
            bar.advance(name, 0)
            summary[name] = study(ctx)
            summary["wall_time_s"][name] = time.perf_counter() - t0
    summary["wall_time_s"]["total"] = time.perf_counter() - started
    summary["launches_computed"] = ctx.computed
    summary_file = ctx.path("summary", ".json")
    summary["files"] = sorted(
        str(f)
        for f in {*out.glob(f"{ctx.prefix}fig*.csv"), *out.glob(f"{ctx.prefix}fig*.png")}
        if not f.name.startswith(f"{ctx.prefix}fig9_height_runs")
    ) + [str(summary_file)]
    summary_file.write_text(json.dumps(summary, indent=2, default=_plain) + "\n")
    return summary


def _plain(value: object) -> object:
    """JSON for what ``json`` does not know (NaN stays NaN, numpy numbers become floats)."""
    return float(value)  # type: ignore[arg-type]


def summary_lines(summary: dict) -> list[str]:
    """A few lines a person reads: per study its launches by status and its result beside
    the seed's, then the launches computed, the time and the files."""
    quick = " (quick grids)" if summary["quick"] else ""
    lines = [f"paper study, {summary['preset']} preset{quick}:"]
    for name in STUDIES:
        part = summary[name]
        lines.append(f"  {name}: {_study_line(name, part)}")
    wall = summary["wall_time_s"]["total"]
    lines.append(f"{summary['launches_computed']} launches computed now, {wall:.0f} s")
    lines.append("files written:")
    lines += [f"  {f}" for f in summary["files"]]
    return lines


def _study_line(name: str, part: dict) -> str:
    if name == "fig6_7_moduli":
        return "; ".join(
            f"bird {m} kg: range {v['min_range_m']:.3g} to {v['max_range_m']:.3g} m"
            for m, v in part.items()
        )
    counts = ", ".join(f"{n} {status}" for status, n in part["statuses"].items())
    text = f"{sum(part['statuses'].values())} launches ({counts})"
    if name == "fig10_y_angle":
        ranges = list(part["range_by_deg"].values())
        if ranges:
            text += f", range {min(ranges):.3g} to {max(ranges):.3g} m"
        return text
    if math.isnan(part["slope"]):
        return f"{text}, no fit (fewer than two completed launches)"
    y, x = ("d", "R") if name == "fig8_pull" else ("R", "x")
    ours = _line(part["slope"], part["intercept"], x)
    return f"{text}, fit {y} = {ours} (seed: {_line(*SEED_FITS[name], x)}; SI units)"


def _line(slope: float, intercept: float, x: str) -> str:
    """``a x + b`` with the sign of b written once."""
    return f"{slope:.4g} {x} {'-' if intercept < 0 else '+'} {abs(intercept):.4g}"
