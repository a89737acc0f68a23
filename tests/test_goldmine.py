"""Table I and Eq. 10 on hand-built states, the initial-state generator, and the
coded transition the env server runs."""

import dataclasses
import random

import numpy as np
import pytest

from moomdp.core import mt19937
from moomdp.core.codec import StateCodec
from moomdp.core.domain import DOES_NOT_ACT
from moomdp.core.protocol import RUNNING
from moomdp.core.seeding import generator
from moomdp.domains.goldmine.coded import CodedGoldmine
from moomdp.domains.goldmine.rules import EAST, GET_GOLD, NOOP, NORTH, SOUTH, WEST, Goldmine, GoldmineSpec

G = 0.9


def state(miners, gold):
    return {"miner": [list(m) for m in miners], "gold": [list(g) for g in gold]}


@pytest.fixture
def paper():
    return Goldmine(GoldmineSpec.preset("paper"))


FAR_GOLD = [(4, 4)]  # keeps the episode running and the reward at 0


@pytest.mark.parametrize(
    ("start", "action", "end"),
    [
        ((1, 1), SOUTH, (1, 1)),  # the wall (1,1,S) from its own cell
        ((1, 0), NORTH, (1, 0)),  # ... and from the cell on its other side
        ((1, 3), NORTH, (1, 3)),  # (1,3,N)
        ((1, 4), SOUTH, (1, 4)),
        ((2, 4), SOUTH, (2, 4)),  # (2,3,N) from above
        ((3, 2), SOUTH, (3, 2)),  # (3,1,N) from above
        ((0, 0), WEST, (0, 0)),  # border
        ((0, 0), SOUTH, (0, 0)),
        ((4, 4), NORTH, (4, 4)),
        ((4, 4), EAST, (4, 4)),
        ((2, 2), NORTH, (2, 3)),  # open moves, North is +y
        ((2, 2), SOUTH, (2, 1)),
        ((2, 2), EAST, (3, 2)),
        ((2, 2), WEST, (1, 2)),
        ((0, 1), EAST, (1, 1)),  # a wall on the S side does not block E/W
    ],
)
def test_moves_and_walls(paper, start, action, end):
    s = state([start, (0, 4), (4, 0)], FAR_GOLD)
    reward, events = paper.step(s, [action, GET_GOLD, GET_GOLD])
    assert s["miner"][0] == list(end)
    assert reward == 0.0
    assert events["wall"] == (1 if start == end else 0)


def test_bracis2016_drops_the_fourth_wall():
    original = Goldmine(GoldmineSpec.preset("bracis2016"))
    s = state([(3, 2), (3, 1), (0, 0)], FAR_GOLD)
    original.step(s, [SOUTH, NORTH, NOOP])
    assert s["miner"][:2] == [[3, 1], [3, 2]]
    assert original.actions[-1] == "noop" and len(original.actions) == 6
    assert len(Goldmine().actions) == 5


def test_gold_reward_is_100(paper):
    s = state([(2, 2), (0, 0), (4, 0)], [(2, 2), (4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, NORTH, NORTH])
    assert reward == 100.0
    assert s["gold"] == [[-1, -1], [4, 4]]
    assert not paper.is_terminal(s)


def test_wall_hits_discount_the_reward(paper):
    s = state([(2, 2), (0, 0), (4, 0)], [(2, 2), (4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, WEST, EAST])  # two border hits
    assert reward == pytest.approx(100.0 * G**3.0, abs=0, rel=1e-15)


def test_one_wall_hit(paper):
    s = state([(2, 2), (1, 1), (4, 0)], [(2, 2), (4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, SOUTH, NORTH])
    assert reward == 100.0 * G**1.5


def test_pairs_are_counted_in_the_next_state(paper):
    # miner 1 steps onto miner 0's cell: s' has one pair, although s had none.
    s = state([(2, 2), (2, 1), (4, 0)], [(2, 2), (4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, NORTH, NORTH])
    assert reward == 100.0 * G**2


def test_three_miners_on_one_cell_are_three_pairs(paper):
    s = state([(2, 2), (2, 2), (2, 2)], [(2, 2), (4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, GET_GOLD, GET_GOLD])
    assert reward == 100.0 * G**6
    assert s["gold"] == [[-1, -1], [4, 4]]  # one piece: the first miner got it


def test_two_pieces_on_one_cell_go_to_two_miners(paper):
    s = state([(2, 2), (2, 2), (0, 0)], [(2, 2), (2, 2), (4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, GET_GOLD, NORTH])
    assert reward == 200.0 * G**2
    assert s["gold"] == [[-1, -1], [-1, -1], [4, 4]]


def test_miners_act_in_agent_order(paper):
    # miner 0 collects first, so miner 1 (arriving later in the order) finds nothing;
    # miner 1's GetGold before a move of miner 0 onto the cell would not see it either.
    s = state([(3, 3), (2, 2), (0, 0)], [(2, 2), (4, 4)])
    reward, events = paper.step(s, [WEST, GET_GOLD, NORTH])
    assert events["gold"] == 1 and s["gold"][0] == [-1, -1]
    assert reward == 100.0  # (2,3) and (2,2): no pair
    s = state([(2, 3), (2, 2), (0, 0)], [(2, 2), (4, 4)])
    reward, _ = paper.step(s, [SOUTH, GET_GOLD, NORTH])
    assert reward == 100.0 * G**2  # miner 0 moved onto (2,2) first: a pair in s'


def test_get_gold_on_an_empty_cell_does_nothing(paper):
    s = state([(1, 2), (0, 0), (4, 0)], FAR_GOLD)
    assert paper.step(s, [GET_GOLD] * 3) == (0.0, {})
    assert s == state([(1, 2), (0, 0), (4, 0)], FAR_GOLD)


def test_terminal_when_all_gold_collected(paper):
    s = state([(4, 4), (0, 0), (4, 0)], [(4, 4)])
    reward, _ = paper.step(s, [GET_GOLD, NORTH, NORTH])
    assert reward == 100.0
    assert paper.is_terminal(s)


def test_base_state_depends_only_on_seed_and_trial(paper):
    a = paper.base_state(generator(0, 3, "env"))
    assert a == paper.base_state(generator(0, 3, "env"))
    assert a != paper.base_state(generator(0, 4, "env"))
    assert len(a["miner"]) == 3 and len(a["gold"]) == 6
    cells = {tuple(o) for objs in a.values() for o in objs}
    assert all(0 <= x < 5 and 0 <= y < 5 for x, y in cells)


def test_episode_start_is_a_cyclic_permutation_within_each_class(paper):
    base = state([(0, 0), (1, 1), (2, 2)], [(0, 1), (0, 2), (0, 3), (0, 4), (1, 0), (2, 0)])
    rng = generator(0, 0, "env")
    seen = set()
    for _ in range(200):
        start = paper.episode_start(base, rng)
        for name in ("miner", "gold"):
            assert sorted(start[name]) == sorted(base[name])
            # Sattolo: one n-cycle, so no object keeps its position
            assert all(p != b for p, b in zip(start[name], base[name]))
        seen.add(tuple(map(tuple, start["miner"])))
    assert seen == {((1, 1), (2, 2), (0, 0)), ((2, 2), (0, 0), (1, 1))}  # the two 3-cycles
    assert base["miner"] == [[0, 0], [1, 1], [2, 2]]  # the base is not modified


def test_wall_outside_the_grid_is_refused():
    with pytest.raises(ValueError, match="not on the 5x5 grid"):
        Goldmine(GoldmineSpec(inner_walls=((5, 1, "N"),)))


@pytest.mark.parametrize(
    ("preset", "miners", "grid", "n_gold"),
    [("paper", 3, 5, 6), ("bracis2016", 3, 5, 2), ("paper", 6, 10, 24)],
)
def test_the_coded_step_is_the_rules_transition_by_transition(preset, miners, grid, n_gold):
    """Random crowded states (miners and gold on three cells anywhere, so pairs, shared
    pieces and every wall occur) and random joint actions, some miners not acting."""
    spec = GoldmineSpec.preset(preset)
    domain = Goldmine(dataclasses.replace(spec, width=grid, height=grid, miners=miners, gold=n_gold))
    codec = StateCodec(domain.dynamic_classes, domain.object_counts)
    coded = CodedGoldmine(domain, codec)
    rng = random.Random(4)
    rewarded = ended = hits = 0
    for _ in range(3000):
        cells = [(rng.randrange(grid), rng.randrange(grid)) for _ in range(3)]
        left = rng.choice((0.1, 0.9))  # the share of gold not yet collected
        gold = [rng.choice(cells) if rng.random() < left else (-1, -1) for _ in range(n_gold)]
        s = state([rng.choice(cells) for _ in range(miners)], gold)
        joint = [None if rng.random() < 0.1 else rng.randrange(domain.spec.n_actions) for _ in range(miners)]
        codes = {name: np.array([c], codec.dtype[name]) for name, c in codec.code(s).items()}
        coded_joint = np.array([[DOES_NOT_ACT if a is None else a for a in joint]])
        reward, ends = np.zeros(1), np.zeros(1, np.bool_)
        slots, done, classes = np.zeros(1, np.int64), np.array([RUNNING]), tuple(codes.values())
        coded.kernel(slots, coded_joint, done, classes, reward, ends, *mt19937.streams(0), coded.tables)
        expected, events = domain.step(s, joint)
        assert {name: c[0].tolist() for name, c in codes.items()} == codec.code(s) and reward[0] == expected
        assert ends[0] == domain.is_terminal(s)
        reward = reward[0]
        rewarded += reward > 0
        hits += events["wall"] > 0
        ended += domain.is_terminal(s)
    assert rewarded > 100 and 0 < ended < 3000 and hits > 300
