"""κ(s, z): what DOO-Q and DQL agents see of a concrete state."""

from moomdp.agent import LearningAgent
from moomdp.config import RunConfig


def key(algorithm, miner, s):
    agent = LearningAgent(RunConfig(algorithm=algorithm), f"miner-{miner}", trial=0)
    return agent.key(s)


S = {"miner": [(0, 0), (1, 2), (3, 3)], "gold": [(1, 1), (4, 4), (-1, -1), (2, 0)]}
OTHERS_SWAPPED = {"miner": [(0, 0), (3, 3), (1, 2)], "gold": S["gold"]}
GOLD_PERMUTED = {"miner": S["miner"], "gold": [(2, 0), (-1, -1), (1, 1), (4, 4)]}
SELF_MOVED = {"miner": [(0, 1), (1, 2), (3, 3)], "gold": S["gold"]}


def test_dooq_key_ignores_who_the_others_are():
    assert key("dooq", 0, S) == key("dooq", 0, OTHERS_SWAPPED)
    assert key("dooq", 0, S) == key("dooq", 0, GOLD_PERMUTED)


def test_dooq_key_keeps_the_agent_itself():
    assert key("dooq", 0, S) != key("dooq", 0, SELF_MOVED)
    # miner 1 sees the same objects but is somewhere else
    assert key("dooq", 1, S) != key("dooq", 0, S)
    assert key("dooq", 0, S) == ((0, 0), (1, 2), (3, 3), (-1, -1), (1, 1), (2, 0), (4, 4))


def test_dooq_two_miners_swapping_places_look_alike_to_the_third():
    a = {"miner": [(0, 0), (1, 2), (3, 3)], "gold": S["gold"]}
    b = {"miner": [(0, 0), (3, 3), (1, 2)], "gold": S["gold"]}
    assert key("dooq", 0, a) == key("dooq", 0, b)
    assert key("dooq", 1, a) != key("dooq", 1, b)


def test_dql_key_is_the_full_concrete_state():
    assert key("dql", 0, S) != key("dql", 0, OTHERS_SWAPPED)
    assert key("dql", 0, S) != key("dql", 0, GOLD_PERMUTED)
    assert key("dql", 0, S) == ((0, 0), (1, 2), (3, 3), (1, 1), (4, 4), (-1, -1), (2, 0))
