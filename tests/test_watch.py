"""The live view: what one frame shows of a state message."""

from moomdp.app.watch import frame
from moomdp.core.config import RunConfig


def test_frame_shows_the_grid_step_episode_and_rewards():
    config = RunConfig(run_id="w", domain_args={"gold": 3})
    domain = config.domain_model
    codec = domain.codec()
    objects = codec.encode({"miner": [(0, 4), (0, 4), (3, 0)], "gold": [(4, 4), (-1, -1), (2, 2)]})
    view = {
        "domain": domain,
        "codec": codec,
        "entry": (0, 12, 7, False, 100.0, 0, objects),
        "tick": 99,
        "results": [(0, 11, 30, 500.0, 120.5, 10.0)],
    }
    lines = frame(view, "w", 0)
    assert lines[1] == "tick 99  episode 12 (learning)  step 7  reward 100.00"
    grid = lines[3:8]
    assert grid[0].split() == [
        "01",
        ".",
        ".",
        ".",
        "*",
    ]  # y = 4 on top: miners 0, 1, then gold at x = 4
    assert grid[2].split() == [".", ".", "*", ".", "."]  # y = 2
    assert grid[4].split() == [".", ".", ".", "2", "."]  # y = 0
    assert lines[-1].split() == ["11", "30", "500.0", "120.50"]


def test_frame_before_the_run_starts():
    assert frame({"domain": None, "entry": None}, "w", 0)[-1] == "waiting for the run..."


def test_frame_of_malformed_objects():
    config = RunConfig(run_id="w")
    domain = config.domain_model
    view = {
        "domain": domain,
        "codec": domain.codec(),
        "entry": (0, 1, 2, False, 0.0, 0, {"miner": b"\xff\x00\x00", "gold": bytes(6)}),
        "tick": 3,
        "results": [],
    }
    assert frame(view, "w", 0)[-1] == "(a state message with malformed objects)"
