"""The live view: what one frame shows of a state message."""

from moomdp.config import RunConfig
from moomdp.goldmine import Goldmine
from moomdp.watch import frame


def test_frame_shows_the_grid_step_episode_and_rewards():
    config = RunConfig(run_id="w")
    objects = {"miner": ((0, 0, 4), (1, 0, 4), (2, 3, 0)), "gold": ((0, 4, 4), (1, -1, -1), (2, 2, 2))}
    view = {
        "domain": Goldmine(config.spec),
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
