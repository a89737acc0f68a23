"""The long run behind the README's table: `pytest -m slow` (a few minutes)."""

import pytest

from moomdp.app.launch import run_loopback
from moomdp.core.config import RunConfig
from moomdp.core.results import curves


@pytest.mark.slow
def test_dooq_reaches_the_published_level_at_episode_5000():
    rows = run_loopback(RunConfig(trials=10, episodes=5000)).rows
    episode, disc, disc_ci, trials = curves(rows, "discounted_return")["dooq"][-1]
    _, steps, steps_ci, _ = curves(rows, "steps")["dooq"][-1]
    assert (episode, trials) == (5000, 10)
    assert abs(disc - 393.8) < disc_ci  # the published mean inside this run's 95% CI
    assert abs(steps - 9.9) < steps_ci
    assert all(r.ret == 600.0 for r in rows if r.episode == 5000)  # every trial collects all gold
