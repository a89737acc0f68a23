"""This checkout's speed against another checkout's, side by side in one run.

    python benchmarks/versions.py OTHER [--rounds 5] [--python OTHER/.venv/bin/python]

OTHER is a checkout of another commit with its own environment (``python3 -m venv
.venv && .venv/bin/pip install -e .`` there, so its kernels are compiled ahead of time
from its own sources). Each round runs the same ``moomdp run`` commands with both, one
after the other: Goldmine DOO-Q at K = 1 and K = 70 trials per message, loopback and
distributed. Printed: each side's median env steps/s and the median of the per-round
ratios (this checkout / OTHER), which is what to read on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
RUNS = {
    "K = 1, loopback": ["--loopback", "--trials", "1", "--episodes", "150"],
    "K = 1, distributed": ["--trials", "1", "--episodes", "100"],
    "K = 70, loopback": ["--loopback", "--trials", "70", "--episodes", "20"],
    "K = 70, distributed": ["--trials", "70", "--episodes", "20"],
}
COMMON = ["--eval-every", "50", "--seed", "1"]


def rate(python: str, cwd: Path, args: list[str]) -> float:
    """env steps/s of one ``moomdp run`` with ``python`` in checkout ``cwd``."""
    with tempfile.TemporaryDirectory() as out:
        done = subprocess.run(
            [python, "-P", "-m", "moomdp", "run", *args, *COMMON, "--out", out],
            cwd=cwd, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        if done.returncode:
            sys.exit(f"{cwd}: moomdp run {' '.join(args)} failed:\n{done.stderr[-2000:]}")
        return json.loads((Path(out) / "summary.json").read_text())["env_steps_per_second"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("other", type=Path, help="the other checkout")
    p.add_argument("--python", help="its interpreter (default: OTHER/.venv/bin/python)")
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    other = args.other.resolve()
    sides = {"this": (sys.executable, HERE), "other": (args.python or str(other / ".venv/bin/python"), other)}
    for python, cwd in sides.values():  # warm each side's just-in-time cache
        rate(python, cwd, ["--loopback", "--trials", "1", "--episodes", "2"])
    print(f"this checkout ({HERE}) against {other}, {args.rounds} rounds")
    print(f"{'run':<22}{'this':>12}{'other':>12}   this/other (per round)")
    for name, run in RUNS.items():
        pairs = [(rate(*sides["this"], run), rate(*sides["other"], run)) for _ in range(args.rounds)]
        ratios = [a / b for a, b in pairs]
        print(
            f"{name:<22}{statistics.median(a for a, _ in pairs):>12,.0f}"
            f"{statistics.median(b for _, b in pairs):>12,.0f}   {statistics.median(ratios):.3f} "
            f"({', '.join(f'{r:.2f}' for r in ratios)})",
            flush=True,
        )


if __name__ == "__main__":
    main()
