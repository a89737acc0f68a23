"""κ(s, z): what DOO-Q and DQL agents see of a concrete state."""

import numpy as np
import pytest

from moomdp.agent import LearningAgent
from moomdp.config import RunConfig
from moomdp.formalism import abstract_state
from moomdp.protocol import ProtocolError


def key(algorithm, miner, s, config=None):
    config = config or RunConfig(algorithm=algorithm)
    codec = LearningAgent.codec(config)
    role = config.roles[config.agent_ids.index(f"miner-{miner}")]
    (k,) = LearningAgent.keys(codec, role, codec.encode_one(s)[None])
    return k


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
    codec = LearningAgent.codec(RunConfig())
    codes = codec.encode_one(S)[None]
    miner, gold = codec.classes["miner"].values, codec.classes["gold"].values

    def kappa(abstracted):
        (row,) = abstract_state(codes, codec.layout, "miner", 1, abstracted).tolist()
        return [miner[c] for c in row[:3]] + [gold[c] for c in row[3:]]

    abstracted = kappa(frozenset({"miner", "gold"}))
    assert abstracted == [(1, 2), (0, 0), (3, 3), (-1, -1), (0, 3), (1, 1), (2, 0), (2, 0), (4, 4)]
    assert kappa(frozenset()) == [(1, 2), (0, 0), (3, 3), *S["gold"]]
    assert kappa(frozenset({"gold"}))[:3] == [(1, 2), (0, 0), (3, 3)]  # SAQL: miners keep their ids


def test_distinct_abstract_states_get_distinct_keys():
    # every placement of miner 0 with the others fixed: 25 cells, 25 keys
    keys = {
        key("dooq", 0, {"miner": [(x, y), (1, 2), (3, 3)], "gold": S["gold"]})
        for x in range(5)
        for y in range(5)
    }
    assert len(keys) == 25


def test_codec_rejects_malformed_objects():
    codec = LearningAgent.codec(RunConfig())
    good = codec.encode_one(S)
    assert codec.decode(codec.parse(good.tobytes(), 1)[0]) == {k: list(v) for k, v in S.items()}
    assert codec.parse(np.stack([good, good]).tobytes(), 2).shape == (2, 9)
    off_grid = good.copy()
    off_grid[0] = 25  # miners have 25 states, gold 36 (collected, or a cell)
    gold_off = good.copy()
    gold_off[8] = 36
    bad = [
        (good[:8].tobytes(), 1),  # an object missing
        (good.tobytes(), 2),  # fewer states than announced
        (off_grid.tobytes(), 1),
        (gold_off.tobytes(), 1),
        (list(good), 1),  # not bytes
    ]
    for blob, n in bad:
        with pytest.raises(ProtocolError):
            codec.parse(blob, n)


def test_large_maps_pack_wide_codes():
    config = RunConfig(grid=20, miners=12, gold=96)
    base = {"miner": [(19, 19)] * 12, "gold": [(-1, -1)] * 96}
    moved = {"miner": [(19, 18)] + [(19, 19)] * 11, "gold": base["gold"]}
    assert key("dooq", 0, base, config) != key("dooq", 0, moved, config)
    codec = LearningAgent.codec(config)
    assert len(codec.classes["gold"].values) == 21 * 21 > 256 and codec.dtype.itemsize == 2
    assert codec.decode(codec.parse(codec.encode_one(moved).tobytes(), 1)[0]) == moved
