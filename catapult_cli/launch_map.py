"""``python -m catapult_cli.launch_map``: build launch maps over grids of growing size and print
their build cost and interpolation error against fresh launches at random actions
(:class:`physics.launch_map.LaunchMap`; a markdown table)."""

from __future__ import annotations

import argparse
import math

from physics.launch_map import LaunchMap
from physics.scenes import beam, ycatapult

# scene name -> (scene class, presets, default preset)
SCENES = {
    "y": (ycatapult.YCatapult, ycatapult.PRESETS, "realistic"),
    "beam": (beam.BeamCatapult, beam.PRESETS, "default"),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m catapult_cli.launch_map",
        description="Build launch maps of a scene over grids of growing size and print the "
        "build cost and the interpolation error against fresh launches at random actions.",
    )
    parser.add_argument("--scene", default="y", choices=sorted(SCENES))
    parser.add_argument(
        "--preset", help="the scene's preset (y: realistic by default; beam: default)"
    )
    parser.add_argument("--pull", nargs=2, type=float, default=(0.03, 0.3), metavar=("LO", "HI"))
    parser.add_argument("--max-angle-deg", type=float, default=60.0)
    parser.add_argument("--max-yaw-deg", type=float, help="add the yaw, in +-this (deg; y only)")
    parser.add_argument(
        "--grids",
        nargs="+",
        default=["8x6", "12x8", "16x10", "24x14"],
        help="nodes per component, e.g. 16x10 (or 16x10x7 with yaw)",
    )
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    scene_class, presets, default_preset = SCENES[args.scene]
    preset = args.preset or default_preset
    if preset not in presets:
        parser.error(f"--preset must be one of {sorted(presets)} for --scene {args.scene}")
    if args.max_yaw_deg is not None and args.scene != "y":
        parser.error("--max-yaw-deg needs --scene y (the beam has no yaw)")
    scene = scene_class(presets[preset])
    bounds = {"pull": tuple(args.pull), "angle": (0.0, math.radians(args.max_angle_deg))}
    if args.max_yaw_deg is not None:
        yaw = math.radians(args.max_yaw_deg)
        bounds["yaw"] = (-yaw, yaw)
    print("| grid | launches | build (s) | median error (m) | p95 (m) | max (m) | failed nodes |")
    print("|---|---|---|---|---|---|---|")
    for grid in args.grids:
        counts = dict(zip(bounds, (int(n) for n in grid.split("x")), strict=True))
        launch_map = LaunchMap.build(scene, bounds, counts)
        err = launch_map.error(scene, args.samples, args.seed)
        print(
            f"| {grid} | {launch_map.build_simulations} | {launch_map.build_wall_time:.1f} | "
            f"{err.median:.2e} | {err.p95:.2e} | {err.max:.2e} | {int(launch_map.failed.sum())} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
