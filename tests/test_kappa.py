"""κ(s, z): what DOO-Q and DQL agents see of a concrete state."""

import random

import pytest

from moomdp.core.config import RunConfig
from moomdp.core.formalism import abstract_state
from moomdp.core.protocol import ProtocolError
from moomdp.learners.agent import LearningAgent


def key(algorithm, miner, s):
    config = RunConfig(algorithm=algorithm)
    codec = config.domain_model.codec()
    agent = LearningAgent(config, f"miner-{miner}")
    return agent.key(codec.code(s))


S = {"miner": [(0, 0), (1, 2), (3, 3)], "gold": [(1, 1), (4, 4), (-1, -1), (2, 0), (2, 0), (0, 3)]}
OTHERS_SWAPPED = {"miner": [(0, 0), (3, 3), (1, 2)], "gold": S["gold"]}
GOLD_PERMUTED = {"miner": S["miner"], "gold": [(2, 0), (-1, -1), (1, 1), (0, 3), (4, 4), (2, 0)]}
SELF_MOVED = {"miner": [(0, 1), (1, 2), (3, 3)], "gold": S["gold"]}


def test_dooq_key_ignores_who_the_others_are():
    assert key("dooq", 0, S) == key("dooq", 0, OTHERS_SWAPPED)
    assert key("dooq", 0, S) == key("dooq", 0, GOLD_PERMUTED)


def test_dooq_key_keeps_the_agent_itself():
    assert key("dooq", 0, S) != key("dooq", 0, SELF_MOVED)
    assert key("dooq", 1, S) != key("dooq", 0, S)  # same objects, another place


def test_dooq_two_miners_swapping_places_look_alike_to_the_third():
    a = {"miner": [(0, 0), (1, 2), (3, 3)], "gold": S["gold"]}
    b = {"miner": [(0, 0), (3, 3), (1, 2)], "gold": S["gold"]}
    assert key("dooq", 0, a) == key("dooq", 0, b)
    assert key("dooq", 1, a) != key("dooq", 1, b)


def test_dql_key_is_the_full_concrete_state():
    assert key("dql", 0, S) != key("dql", 0, OTHERS_SWAPPED)
    assert key("dql", 0, S) != key("dql", 0, GOLD_PERMUTED)


def test_kappa_of_the_formalism():
    abstracted = abstract_state(S, "miner", 1, ("miner", "gold"), frozenset({"miner", "gold"}))
    assert abstracted == ((1, 2), (0, 0), (3, 3), (-1, -1), (0, 3), (1, 1), (2, 0), (2, 0), (4, 4))
    full = abstract_state(S, "miner", 1, ("miner", "gold"), frozenset())
    assert full == ((1, 2), (0, 0), (3, 3), *S["gold"])


@pytest.mark.parametrize("algorithm", ["dooq", "dql", "saql"])
def test_the_agents_key_is_the_formalisms_kappa_in_codes(algorithm):
    config = RunConfig(algorithm=algorithm)
    rng = random.Random(2)
    for role in config.roles:
        agent = LearningAgent(config, role.id)
        for _ in range(300):
            s = {
                "miner": bytes(rng.randrange(25) for _ in range(3)),
                "gold": bytes(rng.randrange(36) for _ in range(6)),
            }
            (view,) = role.views
            kappa = abstract_state(s, "miner", view, ("miner", "gold"), role.abstracted)
            assert agent.key(s) == kappa


def test_distinct_abstract_states_get_distinct_keys():
    # every placement of miner 0 with the others fixed: 25 cells, 25 keys
    keys = {
        key("dooq", 0, {"miner": [(x, y), (1, 2), (3, 3)], "gold": S["gold"]})
        for x in range(5)
        for y in range(5)
    }
    assert len(keys) == 25


def test_codes_on_the_wire_are_the_documented_mixed_radix_numbers():
    codec = RunConfig().domain_model.codec()
    wire = codec.encode(S)
    assert wire["miner"] == bytes([5 * x + y for x, y in S["miner"]])
    assert wire["gold"] == bytes([6 * (x + 1) + (y + 1) for x, y in S["gold"]])
    decoded = {name: codes[0] for name, codes in codec.decode(wire, 1).items()}
    assert codec.attributes(decoded) == {name: list(map(tuple, objs)) for name, objs in S.items()}


def test_codec_rejects_malformed_objects():
    codec = RunConfig().domain_model.codec()
    good = codec.encode(S)
    assert {name: codes.tobytes() for name, codes in codec.decode(good, 1).items()} == good
    bad = [
        {**good, "miner": good["miner"][:2]},  # an object missing
        {**good, "miner": bytes([25, 0, 0])},  # off the grid (codes 0-24)
        {**good, "gold": bytes([36] * 6)},  # gold codes are 0-35
        {**good, "gold": list(good["gold"])},  # not a byte string
        {"miner": good["miner"]},  # a class missing
        [1, 2],
    ]
    for objects in bad:
        with pytest.raises(ProtocolError):
            codec.decode(objects, 1)


def test_large_maps_pack_wide_codes():
    config = RunConfig(domain_args={"grid": 20, "miners": 12, "gold": 96})
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "miner-0")
    base = {"miner": [(19, 19)] * 12, "gold": [(-1, -1)] * 96}
    moved = {"miner": [(19, 18)] + [(19, 19)] * 11, "gold": base["gold"]}
    assert agent.key(codec.code(base)) != agent.key(codec.code(moved))
    assert len(codec.codes["gold"]) == 21 * 21 > 256
    wire = codec.encode(moved)
    assert len(wire["gold"]) == 2 * 96  # two bytes per code
    decoded = {name: codes[0] for name, codes in codec.decode(wire, 1).items()}
    assert codec.attributes(decoded) == moved
    with pytest.raises(ProtocolError):
        codec.decode({**wire, "gold": (21 * 21).to_bytes(2, "little") * 96}, 1)
