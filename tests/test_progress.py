"""Progress without a terminal: lines a log can hold, not a bar redrawn into it."""

import io
import re

from conftest import moomdp

from moomdp.app.progress import LineProgress


def test_a_line_every_interval_and_one_at_the_end():
    out = io.StringIO()
    with LineProgress(40, "dooq 2 trials", out, every=0.0) as bar:
        bar.update(10)
        bar.n = 30
        bar.refresh()
    lines = out.getvalue().splitlines()
    assert [line.split(",")[0] for line in lines] == [
        "dooq 2 trials: 10/40 episodes (25%)",
        "dooq 2 trials: 30/40 episodes (75%)",
        "dooq 2 trials: 30/40 episodes (75%)",
    ]
    assert re.fullmatch(r".*, [\d.]+ ep/s, ETA \d+:\d\d:\d\d", lines[0])
    quiet = io.StringIO()
    with LineProgress(40, "x", quiet, every=3600) as bar:
        bar.update(39)
    assert len(quiet.getvalue().splitlines()) == 1  # only the last


def test_a_run_whose_stderr_is_a_file_logs_lines_not_a_bar(tmp_path):
    done = moomdp("run", "--loopback", "--trials", "2", "--episodes", "20", "--eval-every", "10",
                  "--out", str(tmp_path))  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    assert "dooq 2 trials: 44/44 episodes (100%)" in done.stderr
