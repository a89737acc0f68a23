"""What a run writes in its ``--out`` directory."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from moomdp.app.plotting import plot_curves
from moomdp.core.config import RunConfig
from moomdp.core.results import Row, write_results


def write_outputs(out: Path, config: RunConfig, rows: list[Row], summary: dict[str, Any]) -> None:
    """results.csv, config.json (enough to rerun), summary.json (speed, rejections)
    and learning_curves.png in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_results(out / "results.csv", rows)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_curves(rows, out / "learning_curves.png")
