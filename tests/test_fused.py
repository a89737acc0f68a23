"""The fused engine gives the components' results: every learner, the original codes'
switches, the schedules' variants and a domain that draws, row for row and step for
step; and it refuses, with the reason, what it cannot run."""

import pytest

from moomdp.app.launch import run_loopback
from moomdp.core.config import RunConfig
from moomdp.runtime.component import RunError
from moomdp.runtime.fused import TICKS_PER_CALL, FusedRun

BASE = {"trials": 2, "episodes": 30, "eval_every": 10, "seed": 7}
ORIGINAL_MAQL = {"preset": "bracis2016", "quirks": "maql-actions-by-object,maql-learns-in-evaluations"}
ORIGINAL_SAQL = {"quirks": "fixed-start,resume-after-evaluation,saql-updates-by-name"}
CASES = {
    "every learner that shares nodes, in one run": RunConfig(**BASE, algorithm="dooq,dql,iql,maql,random"),
    "saql": RunConfig(**BASE, algorithm="saql"),
    "the original code's goldmine": RunConfig(**BASE, algorithm="maql,dooq", domain_args=ORIGINAL_MAQL),
    "the original saql's schedule": RunConfig(
        **BASE, algorithm="saql", eval_early=True, eval_cap=200, learn_cap=300, domain_args=ORIGINAL_SAQL
    ),
    "fixed evaluation starts, at the start too": RunConfig(
        **BASE, eval_episodes=3, eval_starts=3, eval_at_start=True, eval_cap=50
    ),
    "predator-prey, whose prey the generators move": RunConfig(
        **BASE, domain="predator-prey", algorithm="dooq,maql"
    ),
    "predator-prey's saql, over joint actions": RunConfig(**BASE, domain="predator-prey", algorithm="saql"),
    "predator-prey as the authors' code ran it": RunConfig(
        **BASE, domain="predator-prey", algorithm="dooq,maql", domain_args={"preset": "tcyb2018"}
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_fused_engine_gives_the_components_results(name):
    config = CASES[name]
    fused = FusedRun(config).run()
    components = run_loopback(config)
    evaluations = config.episodes // config.eval_every + config.eval_at_start
    assert fused.rows == components.rows and len(fused.rows) == config.slots * evaluations
    assert fused.summary()["trial_steps"] == components.summary()["trial_steps"]
    assert fused.episodes_done == components.episodes_done


def test_an_episode_longer_than_a_call_goes_on_where_the_call_stopped():
    """Uncapped first episodes of a large map run thousands of ticks, several calls each,
    with the tables growing between them."""
    config = RunConfig(trials=1, episodes=4, eval_every=2, seed=3, domain_args={"grid": 10, "gold": 24})
    fused = FusedRun(config).run()
    assert max(fused.summary()["trial_steps"].values()) > 3 * TICKS_PER_CALL
    assert fused.rows == run_loopback(config).rows


def test_a_trial_stops_at_its_time_limit_and_says_so(caplog):
    """Past its time limit a trial starts no other episode: the first one is its last."""
    fused = FusedRun(RunConfig(trials=2, episodes=50, eval_every=10, time_limit=1e-9)).run()
    assert fused.episodes_done == 2 and fused.rows == [] and not fused.evaluations.open
    stopped = [r.getMessage() for r in caplog.records if "time limit" in r.getMessage()]
    assert stopped == [f"trial {t} stopped at its time limit after episode 0" for t in (0, 1)]


@pytest.mark.parametrize(
    ("config", "reason"),
    [
        (RunConfig(algorithm="examples.hysteretic:HystereticQ"), "runs the built-in learners, not examples"),
        (RunConfig(domain="climbing"), "domain climbing has no compiled transition"),
        (RunConfig(checkpoint_every=10), "takes no checkpoints"),
    ],
)
def test_it_refuses_what_it_cannot_run_and_says_why(config, reason):
    with pytest.raises(RunError, match=reason):
        FusedRun(config)
