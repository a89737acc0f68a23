"""Evaluations of several episodes from fixed starts: the starts, the env server's use
of them, and results.csv's means."""

import pytest
from conftest import moomdp

from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.evaluation_starts import EvaluationStarts
from moomdp.core.protocol import TERMINAL
from moomdp.core.results import Row, read_results, write_results
from moomdp.domains.predator_prey import PredatorPrey
from moomdp.runtime.episode import Environments


def test_the_starts_are_the_runs_and_each_evaluation_episode_shuffles_its_objects():
    domain = PredatorPrey()
    starts = EvaluationStarts(domain, seed=5, count=4)
    assert starts.starts == EvaluationStarts(domain, seed=5, count=4).starts
    assert starts.starts != EvaluationStarts(domain, seed=6, count=4).starts
    assert len({str(s) for s in starts.starts}) == 4
    for trial, episode, place in ((0, 10, 1), (3, 10, 1), (0, 11, 5)):
        got = starts.start(trial, episode, place)
        fixed = starts.starts[place % 4]
        assert got == starts.start(trial, episode, place)  # by seed, trial and episode only
        for name in fixed:
            assert sorted(got[name]) == sorted(fixed[name])  # the same objects, shuffled
    shuffles = {str(starts.start(t, 10, 1)) for t in range(8)}
    assert len(shuffles) > 1  # which predator stands where varies between trials
    got = starts.start(0, 10, 1)
    got["prey"][0][0] = 99
    assert starts.starts[1]["prey"][0][0] != 99 and starts.start(0, 10, 1) != got


def test_an_evaluation_episode_from_a_fixed_start_draws_nothing_from_the_trials_generator():
    domain = PredatorPrey()
    starts = EvaluationStarts(domain, seed=5, count=4)
    envs = Environments(domain, 0.9, 5, 0, 2, 2, starts)
    envs.new_trial(1)
    before = envs.rngs[1].getstate()
    envs.start(1, 0, True, 0, place=2)
    assert envs.rngs[1].getstate() == before
    assert envs.state(1) == starts.start(1, 0, 2)
    envs.done[1] = TERMINAL  # a learning episode next, drawn from the trial's generator
    envs.start(1, 1, False, 0)
    assert envs.rngs[1].getstate() != before


def test_an_evaluations_row_holds_its_means_and_a_whole_step_count_reads_as_before(tmp_path):
    rows = [Row("dooq", 0, 5, 63.12, 2.0, 0.25, 11964.5), Row("dooq", 0, 0, 101.0, 2.0, 0.5, 0.0)]
    write_results(tmp_path / "results.csv", rows)
    assert (tmp_path / "results.csv").read_text().splitlines()[1:] == [
        "dooq,0,0,101,2.0,0.5,0.0",
        "dooq,0,5,63.12,2.0,0.25,11964.5",
    ]
    assert read_results(tmp_path / "results.csv") == sorted(rows)


def test_a_run_with_evaluations_of_several_episodes_writes_one_row_per_evaluation(tmp_path):
    done = moomdp(
        "run", "--loopback", "--domain", "climbing", "--trials", "2", "--episodes", "6", "--eval-every", "3",
        "--eval-episodes", "4", "--eval-starts", "2", "--eval-at-start", "true", "--out", str(tmp_path),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = read_results(tmp_path / "results.csv")
    assert [(r.trial, r.episode) for r in rows] == [(t, e) for t in (0, 1) for e in (0, 3, 6)]
    # one-step episodes: the mean of four is 1 (their sum would be 4), and the returns are
    # means of four of the game's integer payoffs, not all whole
    assert all(r.steps == 1 and (r.ret * 4).is_integer() for r in rows)
    assert not all(r.ret.is_integer() for r in rows)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"eval_episodes": 0}, "eval-episodes must be between 1 and 1,000,000,000"),
        ({"eval_starts": -1}, "eval-starts must be between 0 and 100,000"),
        ({"episodes": 10**9, "eval_every": 1, "eval_episodes": 5}, "a trial's episodes must stay below"),
    ],
)
def test_evaluation_settings_out_of_range_are_refused(fields, message):
    with pytest.raises(ConfigError, match=message):
        RunConfig(**fields)


def test_a_true_or_false_flag_says_what_it_takes(tmp_path):
    done = moomdp("run", "--loopback", "--eval-at-start", "maybe", "--out", str(tmp_path))
    assert done.returncode == 2
    assert "argument --eval-at-start: 'maybe' is not true or false" in done.stderr
