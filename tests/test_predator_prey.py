"""Predator-Prey: its rules step by step, what a predator sees and its κ, and the
domain through the runtime."""

import random

import pytest
from conftest import loopback_results, moomdp

from moomdp.core.config import RunConfig
from moomdp.domains.predator_prey import CAPTURED, FAR, LEAVING, PredatorPrey, PredatorPreyParams
from moomdp.learners.agent import LearningAgent
from moomdp.testing import check_domain

NORTH, SOUTH, WEST, EAST = range(4)
GONE = [CAPTURED, CAPTURED]


class Scripted(random.Random):
    """A generator whose ``randrange`` gives ``moves`` in turn: the preys' moves."""

    def __init__(self, *moves: int) -> None:
        super().__init__(0)
        self.moves = list(moves)

    def randrange(self, *args: int) -> int:
        return self.moves.pop(0)


@pytest.mark.parametrize("preset", ["clean", "tcyb2018"])
def test_it_passes_the_checker(preset):
    assert check_domain(PredatorPrey(PredatorPreyParams(preset=preset)), 1500) == 1500


def test_preys_move_first_then_predators_and_the_border_clamps():
    domain, rng = PredatorPrey(), Scripted(NORTH, WEST)
    state = {"predator": [[0, 0], [9, 9], [4, 4]], "prey": [[0, 9], [5, 5]]}
    assert domain.step(state, [SOUTH, EAST, NORTH], rng) == 1.0
    assert state == {"predator": [[0, 0], [9, 9], [4, 5]], "prey": [[0, 9], GONE]}
    assert not domain.terminal(state) and not rng.moves


def test_a_capture_is_a_predator_on_the_prey_after_the_step_and_a_swap_is_none():
    domain = PredatorPrey()
    # prey 0 steps north onto (3, 3), which predator 0 leaves; prey 1 and predator 1 swap
    state = {"predator": [[3, 3], [6, 6], [0, 0]], "prey": [[3, 2], [6, 7]]}
    assert domain.step(state, [WEST, NORTH, SOUTH], Scripted(NORTH, SOUTH)) == 0.0
    assert state == {"predator": [[2, 3], [6, 7], [0, 0]], "prey": [[3, 3], [6, 6]]}
    # the same, but predator 0 steps onto (3, 3) as the prey does
    state = {"predator": [[2, 3], [6, 6], [0, 0]], "prey": [[3, 2], [6, 7]]}
    assert domain.step(state, [EAST, NORTH, SOUTH], Scripted(NORTH, SOUTH)) == 1.0
    assert state["prey"] == [GONE, [6, 6]]


def both_preys_to_one_predator(preset: str, capturer: int) -> tuple[PredatorPrey, dict, float]:
    """The step in which predator ``capturer`` ends on the cell both preys step to."""
    domain = PredatorPrey(PredatorPreyParams(preset=preset))
    state = {"predator": [[0, 0], [8, 8], [8, 0]], "prey": [[2, 3], [4, 3]]}
    state["predator"][capturer] = [3, 4]
    joint = [NORTH] * 3
    joint[capturer] = SOUTH
    return domain, state, domain.step(state, joint, Scripted(EAST, WEST))


def test_one_predator_captures_both_preys_on_its_cell_and_the_episode_ends_there():
    domain, state, reward = both_preys_to_one_predator("clean", 1)
    assert reward == 2.0 and state["prey"] == [GONE, GONE] and domain.terminal(state)


def test_tcyb2018_ends_the_episode_a_step_late_unless_the_first_predator_made_the_capture():
    domain, state, reward = both_preys_to_one_predator("tcyb2018", 1)
    leaving = [LEAVING, LEAVING]
    assert reward == 2.0 and state["prey"] == [leaving, leaving] and not domain.terminal(state)
    assert domain.step(state, [NORTH] * 3, Scripted()) == 0.0  # the preys draw no move
    assert state["prey"] == [GONE, GONE] and domain.terminal(state)
    domain, state, reward = both_preys_to_one_predator("tcyb2018", 0)
    assert reward == 2.0 and domain.terminal(state)


def test_a_predator_sees_offsets_within_its_window_and_nothing_else():
    domain = PredatorPrey()  # depth 3: a 7x7 window, offsets coded (dx + 3) * 7 + dy + 3
    me = domain.agents[0]
    assert domain.sight(me, (4, 4), "prey", (5, 6)) == (4 * 7 + 5, 1 + 4)
    assert domain.sight(me, (4, 4), "prey", (1, 1)) == (0, 18)
    assert domain.sight(me, (4, 4), "prey", (8, 4)) == (49, FAR)  # dx = 4
    assert domain.sight(me, (4, 4), "prey", (CAPTURED, CAPTURED)) == (49, FAR)
    assert domain.sight(me, (4, 4), "prey", (LEAVING, LEAVING)) == (49, FAR)


def kappa(preset: str, algorithm: str, predators: list, preys: list) -> tuple[int, ...]:
    config = RunConfig(domain="predator-prey", algorithm=algorithm, domain_args={"preset": preset})
    agent = LearningAgent(config, "predator-0", algorithm)
    return agent.key(agent.codec.code({"predator": predators, "prey": preys}))


def test_kappa_lists_each_class_nearest_first_without_the_predators_own_position():
    # from predator 0 at (4, 4): predator 1 at offset (1, 0), seen 31, and predator 2 at
    # (0, 1), seen 25, both at distance 1; prey 0 at (2, 2), seen 40, prey 1 at (0, -1), 23
    predators, preys = [[4, 4], [5, 4], [4, 5]], [[6, 6], [4, 3]]
    assert kappa("clean", "dooq", predators, preys) == (0, 25, 31, 23, 40)
    # the same scene with predators 1 and 2 swapped is the same κ, as is the scene seen
    # from elsewhere on the grid
    assert kappa("clean", "dooq", [[4, 4], [4, 5], [5, 4]], preys) == (0, 25, 31, 23, 40)
    assert kappa("clean", "dooq", [[1, 1], [2, 1], [1, 2]], [[3, 3], [1, 0]]) == (0, 25, 31, 23, 40)
    # the authors' stable sort keeps equal distances in id order (A3)
    assert kappa("tcyb2018", "dooq", predators, preys) == (0, 31, 25, 23, 40)
    assert kappa("tcyb2018", "dooq", [[4, 4], [4, 5], [5, 4]], preys) == (0, 25, 31, 23, 40)
    # DQL keeps the ids: every object in id order
    assert kappa("clean", "dql", predators, preys) == (0, 31, 25, 40, 23)
    # unseen objects come last, all alike
    assert kappa("clean", "dooq", predators, [[9, 9], [4, 3]]) == (0, 25, 31, 23, 49)
    assert kappa("clean", "dooq", predators, [GONE, [9, 0]]) == (0, 25, 31, 49, 49)


def test_it_runs_as_processes_as_in_loopback(tmp_path_factory, tmp_path):
    args = ["--domain", "predator-prey", "--algorithm", "dooq,maql", "--trials", "2", "--episodes", "20",
            "--eval-every", "10", "--eval-episodes", "3", "--eval-starts", "5", "--eval-at-start", "true",
            "--learn-cap", "100", "--eval-cap", "100", "--seed", "4"]  # fmt: skip
    expected = loopback_results(tmp_path_factory, args)
    done = moomdp("run", *args, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "results.csv").read_text() == expected
    assert len(expected.splitlines()) == 1 + 2 * 2 * 3  # two algorithms, two trials, three evaluations
