"""Predator-Prey: its rules step by step, what a predator sees and its κ, and the
domain through the runtime."""

import dataclasses
import random

import numpy as np
import pytest
from conftest import loopback_results, moomdp
from learners import observe, rows, stream

from moomdp.core.algorithms import roles, unsupported
from moomdp.core.config import RunConfig
from moomdp.core.domain import DOES_NOT_ACT, UNSEEN_RANK
from moomdp.core.protocol import NO_ACTION, RUNNING, TERMINAL
from moomdp.core.seeding import generator
from moomdp.domains.predator_prey import CAPTURED, LEAVING, PredatorPrey, PredatorPreyParams
from moomdp.learners import dooq
from moomdp.learners.agent import LearningAgent
from moomdp.learners.qtable import EMPTY
from moomdp.runtime.episode import joint_actions, move_table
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
    assert domain.sight(me, (4, 4), "prey", (8, 4)) == (49, UNSEEN_RANK)  # dx = 4
    assert domain.sight(me, (4, 4), "prey", (CAPTURED, CAPTURED)) == (49, UNSEEN_RANK)
    assert domain.sight(me, (4, 4), "prey", (LEAVING, LEAVING)) == (49, UNSEEN_RANK)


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


@pytest.mark.parametrize("algorithms", ["dooq,maql", "saql"])
def test_it_runs_as_processes_as_in_loopback(tmp_path_factory, tmp_path, algorithms):
    args = ["--domain", "predator-prey", "--algorithm", algorithms, "--trials", "2", "--episodes", "20",
            "--eval-every", "10", "--eval-episodes", "3", "--eval-starts", "5", "--eval-at-start", "true",
            "--learn-cap", "100", "--eval-cap", "100", "--seed", "4"]  # fmt: skip
    expected = loopback_results(tmp_path_factory, args)
    done = moomdp("run", *args, "--out", str(tmp_path), timeout=300)  # the first after an install compiles
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "results.csv").read_text() == expected
    runs = len(algorithms.split(",")) * 2  # two trials of each
    assert len(expected.splitlines()) == 1 + runs * 3  # three evaluations


# The learners as the authors' code ran them (the tcyb2018 preset's quirks)

S1 = 0


def test_the_cache_on_prior_tie_rule_by_hand():
    q, best, policy = rows(1, 4)
    update = dooq.update_on_prior_tie
    assert update(q, best, policy, S1, 0, 1.0, True) == 1  # a first visit only sets the entry
    assert q[S1].tolist() == [1.0, -1, -1, -1] and best[S1] == 1.0 and policy[S1] == EMPTY
    assert update(q, best, policy, S1, 0, 2.0, True) == 0  # raised, no tie before it: cleared
    assert q[S1, 0] == 2.0 and policy[S1] == EMPTY
    update(q, best, policy, S1, 1, 2.0, True)
    update(q, best, policy, S1, 2, 0.5, True)
    update(q, best, policy, S1, 2, 1.0, True)  # raised below two tied maxima: pi(s1) is that action
    assert q[S1].tolist() == [2.0, 2.0, 1.0, -1] and policy[S1] == 2
    update(q, best, policy, S1, 0, 1.5, True)  # lower: nothing changes
    assert q[S1, 0] == 2.0 and policy[S1] == 2
    assert update(q, best, policy, S1, 3, 0.0, False) == 1 and q[S1, 3] == 0.0  # stored at 0
    mt, pos = stream(3)
    evaluation = [dooq.act_on_cache(q, policy, S1, False, 0.0, 4, mt, pos, 0) for _ in range(20)]
    learning = [dooq.act_on_cache(q, policy, S1, True, 0.0, 4, mt, pos, 0) for _ in range(40)]
    assert evaluation == [2] * 20  # the cache, where set, in evaluations only
    assert set(learning) == {0, 1}  # learning: an argmax of Q, ties drawn at random


def agent_and_codes(preset: str, algorithm: str, agent: str = "predator-0", epsilon: float = 0.1):
    config = RunConfig(
        domain="predator-prey", algorithm=algorithm, domain_args={"preset": preset}, epsilon=epsilon
    )
    learner = LearningAgent(config, agent, algorithm)
    return (
        config,
        learner,
        lambda predators, preys: learner.codec.code({"predator": predators, "prey": preys}),
    )


def test_a_first_visit_takes_the_reward_alone():
    config, agent, codes = agent_and_codes("tcyb2018", "dooq")
    preys = [[9, 9], [5, 6]]
    states = [codes([[4, 4], [0, 0], [0, 9]], preys), codes([[4, 5], [0, 0], [0, 9]], preys)]
    q: dict = {}  # the rule by hand: a new entry is r; a known one max(Q, r + gamma max Q(s'))

    def step(episode, k, reward, done, state):
        action = observe(agent, episode, k, False, reward, done, states[state])
        if k > 0:
            seen = [v for (s, _), v in q.items() if s == state and done != TERMINAL]
            bootstrap = config.gamma * max(seen) if seen else 0.0
            q[step.last] = max(q[step.last], reward + bootstrap) if step.last in q else reward
        step.last = (state, action)

    for episode in range(12):  # s0 -> s1 -> end, rewarded at the end
        step(episode, 0, 0.0, RUNNING, 0)
        step(episode, 1, 0.0, RUNNING, 1)
        step(episode, 2, 1.0, TERMINAL, 0)
    assert any(v == config.gamma for (s, _), v in q.items() if s == 0)  # bootstrapped on a later visit
    for (state, action), value in q.items():
        assert agent.value(0, agent.key(states[state]), action) == value, (state, action)


@pytest.mark.parametrize(("preset", "alike"), [("clean", True), ("tcyb2018", False)])
def test_a_predator_that_sees_nothing_moves_at_random_under_tcyb2018(preset, alike):
    _, agent, codes = agent_and_codes(preset, "dooq", epsilon=0.0)
    blind = codes([[0, 0], [9, 9], [9, 0]], [[9, 5], [5, 9]])
    learned = observe(agent, 0, 0, False, 0.0, RUNNING, blind)
    observe(agent, 0, 1, False, 1.0, TERMINAL, blind)
    assert agent.value(0, agent.key(blind), learned) == 1.0
    greedy = [observe(agent, 1, k, True, 0.0, RUNNING, blind) for k in range(30)]
    assert (greedy == [learned] * 30) == alike


def test_maql_under_tcyb2018_learns_for_the_first_predator_only():
    joint = [3, 2, 1]  # north... as agent 0, 1, 2 moved: index (3 * 4 + 2) * 4 + 1 = 57
    state = [[[4, 4], [5, 5], [3, 3]], [[4, 6], [9, 9]]]
    for agent_id, keyed, random_moves in (("predator-0", 57, False), ("predator-1", 57 % 16, True)):
        _, agent, codes = agent_and_codes("tcyb2018", "maql", agent_id, epsilon=0.0)
        s = codes(*state)
        observe(agent, 0, 0, False, 0.0, RUNNING, s, joint=[0, 0, 0])
        observe(agent, 0, 1, False, 1.0, TERMINAL, s, joint=joint)
        row = agent.table.row_values(agent.table.lookup(0, agent.key(s)))
        assert [a for a, v in enumerate(row) if v >= 0] == [keyed]
        greedy = {observe(agent, 1, k, True, 0.0, RUNNING, s, joint=joint) for k in range(30)}
        assert (len(greedy) > 1) == random_moves  # predator 0 plays its part of the best joint action


def test_dql_under_tcyb2018_lists_the_predators_it_sees_first():
    # from (4, 4): predator 1 at (9, 9) is unseen, predator 2 at (5, 4) seen (31); the
    # preys stay in id order with the unseen one in place
    predators, preys = [[4, 4], [9, 9], [5, 4]], [[0, 0], [4, 3]]
    assert kappa("clean", "dql", predators, preys) == (0, 49, 31, 49, 23)
    assert kappa("tcyb2018", "dql", predators, preys) == (0, 31, 49, 49, 23)


def test_random_predators_draw_every_move_from_their_generator_and_keep_no_table():
    config, agent, codes = agent_and_codes("clean", "random")
    s = codes([[4, 4], [5, 5], [3, 3]], [[4, 6], [9, 9]])
    moves = [observe(agent, 0, k, k % 2, 1.0 * (k % 3), RUNNING, s) for k in range(40)]
    draws = generator(config.seed, 0, "predator-0")
    assert moves == [draws.randrange(4) for _ in range(40)]
    assert agent.table.entries[0] == 0 and not len(agent.table.rows_of(0))


def test_a_domain_that_asks_for_a_quirk_no_kernel_has_is_refused():
    misspelled = PredatorPrey()
    misspelled.quirks = frozenset({"first-visit-rewards"})
    assert unsupported("dooq", misspelled) == (
        "domain predator-prey asks for quirks no learner has: first-visit-rewards"
    )
    assert unsupported("dooq", PredatorPrey(PredatorPreyParams(preset="tcyb2018"))) == ""


# SAQL as the authors ran it: one learner moving every predator each step


def test_saql_sends_one_joint_action_that_moves_every_predator():
    domain = PredatorPrey()
    (role,) = roles("saql", domain)
    assert role.n_actions == 64 and role.moves((1 * 4 + 2) * 4 + 3) == ((0, 1), (1, 2), (2, 3))
    moves = move_table((role,), 3)
    joint, ended = np.zeros((2, 3), np.int64), np.zeros(2, np.int64)
    done = np.array([RUNNING, TERMINAL], np.uint8)
    replies = np.array([[63, NO_ACTION]], np.uint8)
    assert joint_actions(replies, np.arange(2), done, moves, joint, ended) == 1 and ended[0] == 1
    assert joint[0].tolist() == [3, 3, 3] and joint[1].tolist() == [DOES_NOT_ACT] * 3
    # Goldmine's SAQL moves one miner a step: the others do not act
    (miners,) = RunConfig(algorithm="saql").roles
    assert move_table((miners,), 3)[0, 7].tolist() == [DOES_NOT_ACT, 2, DOES_NOT_ACT]


@pytest.mark.parametrize("preset", ["clean", "tcyb2018"])
def test_saqls_state_is_every_predators_view_in_predator_order(preset):
    config = RunConfig(domain="predator-prey", algorithm="saql", domain_args={"preset": preset})
    saql = LearningAgent(config, "saql", "saql")
    dooq_config = dataclasses.replace(config, algorithm="dooq")
    predators = [LearningAgent(dooq_config, f"predator-{k}", "dooq") for k in range(3)]
    rng = random.Random(5)
    cells = [*range(10)]
    for _ in range(300):
        s = saql.codec.code({
            "predator": [[rng.choice(cells), rng.choice(cells)] for _ in range(3)],
            "prey": [[rng.choice([*cells, CAPTURED]), rng.choice(cells)] for _ in range(2)],
        })  # fmt: skip
        assert saql.key(s) == sum((p.key(s) for p in predators), ())


def test_saql_learns_the_joint_action_it_sent_with_the_alpha_rule():
    config, agent, codes = agent_and_codes("clean", "saql", "saql", epsilon=0.0)
    s = codes([[4, 4], [5, 5], [3, 3]], [[4, 6], [9, 9]])
    sent = observe(agent, 0, 0, False, 0.0, RUNNING, s)
    observe(agent, 0, 1, False, 1.0, TERMINAL, s)
    row = agent.table.row_values(agent.table.lookup(0, agent.key(s)))
    assert [a for a, v in enumerate(row) if v >= 0] == [sent] and row[sent] == config.alpha
    assert {observe(agent, 1, k, True, 0.0, RUNNING, s) for k in range(10)} == {sent}  # greedy
