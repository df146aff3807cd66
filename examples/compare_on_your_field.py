"""Compare the safety filters on your own obstacle field, written as a scenario file.

    python examples/compare_on_your_field.py [--duration 5] [--out examples_out/field]

Writes ``my_field.toml`` (edit it: every key is in docs/scenarios.md), then flies it with every filter
as ``quadcbf paper --scenarios my_field.toml --filters none,c3bf,distance,c3bf-rotor`` would, and prints
Tables IV-VI (each filter but none also with robust = "auto", as the paper command does). The same from the
shell: ``quadcbf paper --scenarios my_field.toml --set duration=5``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from quadcbf.paper import run_paper
from quadcbf.reporting.tables import format_terminal_tables

FIELD = """\
name = "my_field"
description = "Three pillars and a ball across a straight 6 m flight"
duration = {duration}

[trajectory]
kind = "minsnap"
waypoints = [[0.0, 0.0, 1.0], [6.0, 0.5, 1.2]]
speed = 1.2

[[obstacles]]
shape = "cylinder"
center = [1.8, 0.1, 1.0]
radius = 0.25
height = 3.0

[[obstacles]]
shape = "cylinder"
center = [3.2, 0.5, 1.0]
radius = 0.3
height = 3.0

[[obstacles]]
shape = "sphere"
center = [4.6, 0.3, 1.1]
radius = 0.35

[[obstacles]]
shape = "box"
center = [2.6, -1.2, 1.0]
size = [0.6, 0.6, 2.0]
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=8.0, help="flight length (s)")
    parser.add_argument("--filters", default="none,c3bf,distance,c3bf-rotor")
    parser.add_argument("--out", type=Path, default=Path("examples_out/field"))
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    field = args.out / "my_field.toml"
    field.write_text(FIELD.format(duration=args.duration))
    results = run_paper(args.out, args.filters.split(","), plots=not args.no_plots, video=False, scenarios=[field])
    print(format_terminal_tables(results))
    print(f"report: {args.out / 'report.html'}")


if __name__ == "__main__":
    main()
