"""The episode schedule: learning episodes, a greedy evaluation after every eval_every."""

from moomdp.core.config import RunConfig
from moomdp.core.schedule import Episode, trial_schedule


def test_schedule_interleaves_evaluations_and_caps():
    config = RunConfig(episodes=5, eval_every=2, learn_cap=7, eval_cap=9)
    assert list(trial_schedule(config)) == [
        Episode(False, 0, 7), Episode(False, 1, 7), Episode(True, 2, 9),
        Episode(False, 2, 7), Episode(False, 3, 7), Episode(True, 4, 9),
        Episode(False, 4, 7),
    ]  # fmt: skip


def test_a_schedule_of_a_billion_episodes_is_computed_per_episode():
    schedule = trial_schedule(RunConfig(episodes=10**9, eval_every=100))
    assert len(schedule) == 10**9 + 10**7
    assert schedule[len(schedule) - 1] == Episode(True, 10**9, 500)
    assert schedule[101] == Episode(False, 100, 0)
