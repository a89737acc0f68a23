"""The episode schedule: learning episodes, an evaluation after every eval_every."""

from moomdp.core.config import RunConfig
from moomdp.core.schedule import Episode, trial_schedule


def test_schedule_interleaves_evaluations_and_caps():
    config = RunConfig(episodes=5, eval_every=2, learn_cap=7, eval_cap=9)
    assert list(trial_schedule(config)) == [
        Episode(False, 0, 7), Episode(False, 1, 7), Episode(True, 2, 9, 0, True),
        Episode(False, 2, 7), Episode(False, 3, 7), Episode(True, 4, 9, 0, True),
        Episode(False, 4, 7),
    ]  # fmt: skip


def test_evaluations_of_several_episodes_and_one_before_learning():
    config = RunConfig(episodes=4, eval_every=2, eval_episodes=3, eval_at_start=True, learn_cap=7, eval_cap=9)
    evaluation = [Episode(True, learned, 9, j, j == 2) for learned in (0, 2, 4) for j in range(3)]
    assert list(trial_schedule(config)) == [
        *evaluation[:3], Episode(False, 0, 7), Episode(False, 1, 7),
        *evaluation[3:6], Episode(False, 2, 7), Episode(False, 3, 7),
        *evaluation[6:],
    ]  # fmt: skip


def test_an_early_evaluation_runs_before_its_block_s_last_learning_episode_and_keeps_its_label():
    config = RunConfig(episodes=5, eval_every=2, eval_early=True, learn_cap=7, eval_cap=9)
    schedule = list(trial_schedule(config))
    assert schedule == [
        Episode(False, 0, 7), Episode(True, 1, 9, 0, True, True), Episode(False, 1, 7),
        Episode(False, 2, 7), Episode(True, 3, 9, 0, True, True), Episode(False, 3, 7),
        Episode(False, 4, 7),
    ]  # fmt: skip
    assert [e.label for e in schedule if e.evaluation] == [2, 4]


def test_a_schedule_of_a_billion_episodes_is_computed_per_episode():
    schedule = trial_schedule(RunConfig(episodes=10**9, eval_every=100))
    assert len(schedule) == 10**9 + 10**7
    assert schedule[len(schedule) - 1] == Episode(True, 10**9, 500, 0, True)
    assert schedule[101] == Episode(False, 100, 0)
