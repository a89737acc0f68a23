"""Key expressions and message envelopes."""

import msgpack
import pytest
import zenoh

from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.protocol import SCHEMA_VERSION, Keys, ProtocolError, decode, encode
from moomdp.runtime.bus import key_matches


@pytest.mark.parametrize(
    ("expr", "key"),
    [
        ("moomdp/r/action/*", "moomdp/r/action/miner-0"),
        ("moomdp/r/action/*", "moomdp/r/action/miner-0/x"),
        ("moomdp/r/alive/**", "moomdp/r/alive/agent/miner-1"),
        ("moomdp/r/alive/**", "moomdp/r/alive"),
        ("moomdp/r/state", "moomdp/r/state"),
        ("moomdp/r/state", "moomdp/r/statex"),
        ("moomdp/*/state", "moomdp/other/state"),
        ("**/state", "moomdp/r/state"),
    ],
)
def test_loopback_matching_agrees_with_zenoh(expr, key):
    assert key_matches(expr, key) == zenoh.KeyExpr(expr).intersects(zenoh.KeyExpr(key))


def test_round_trip_and_envelope_checks():
    payload = encode("state", "r1", tick=3, trials=[])
    assert decode(payload, "state", "r1") == {
        "v": SCHEMA_VERSION,
        "kind": "state",
        "run": "r1",
        "tick": 3,
        "trials": (),
    }
    cases = {
        b"\xc1garbage": "undecodable",
        msgpack.packb([1, 2]): "not a map",
        msgpack.packb({"v": 99, "kind": "state", "run": "r1"}): "schema version",
        encode("action", "r1"): "wrong kind",
        encode("state", "r2"): "foreign run",
        b"\x00" * (5 * 1024 * 1024): "oversized",
    }
    for payload, reason in cases.items():
        with pytest.raises(ProtocolError) as err:
            decode(payload, "state", "r1")
        assert err.value.reason == reason


def test_keys_of_a_run():
    k = Keys("r1")
    assert (k.state, k.action("miner-2"), k.alive("agent", "miner-2")) == (
        "moomdp/r1/state",
        "moomdp/r1/action/miner-2",
        "moomdp/r1/alive/agent/miner-2",
    )


def test_config_round_trip_is_strict():
    config = RunConfig(trials=3, domain_args={"preset": "bracis2016"})
    assert RunConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match="unknown configuration fields: bogus"):
        RunConfig.from_dict({**config.to_dict(), "bogus": 1})
    with pytest.raises(ConfigError, match="trials has the wrong type"):
        RunConfig.from_dict({**config.to_dict(), "trials": "3"})
    with pytest.raises(ConfigError, match="preset must be one of"):
        RunConfig(domain_args={"preset": "nope"})


def test_rejection_counts_stay_bounded_under_made_up_keys():
    import logging

    from moomdp.core.protocol import Rejections

    r = Rejections(logging.getLogger("test"))
    for i in range(10_000):
        r.add(f"moomdp/r/action/intruder-{i}", "unknown agent")
    assert len(r.counts) == Rejections.MAX_KINDS + 1
    assert r.total == 10_000 and r.counts[("(other keys)", "unknown agent")] == 10_000 - Rejections.MAX_KINDS


def test_a_learner_whose_actions_do_not_fit_the_action_byte_is_refused():
    assert RunConfig(algorithm="saql", domain_args={"miners": 42}).roles[0].n_actions == 210  # fits below 255
    with pytest.raises(ConfigError, match="saql on goldmine has too many actions for one byte"):
        RunConfig(algorithm="saql", domain_args={"miners": 60})


def test_maql_beyond_its_joint_action_limit_is_refused():
    five = RunConfig(algorithm="maql", domain_args={"miners": 5})  # 5**5 = 3125 joint actions
    assert five.algorithm == "maql"
    with pytest.raises(ConfigError, match="maql on 6 agents has 15,625 joint actions per state"):
        RunConfig(algorithm="maql", domain_args={"miners": 6})


def test_only_learners_that_share_their_nodes_share_a_run():
    both = RunConfig(algorithm="dooq,dql", trials=3, first_trial=10)
    assert both.trial_numbers == range(10, 16) and both.batch == 6
    pairs = [("dooq", 10), ("dooq", 12), ("dql", 10), ("dql", 12)]
    assert [both.trial_of(n) for n in (10, 12, 13, 15)] == pairs
    assert both.trial_label(13) == "dql/10" and RunConfig(first_trial=10).trial_label(13) == "13"
    why = "only dooq, dql, iql, maql, random and learners of your own share a run"
    for algorithm in ("dql,saql", "saql,dooq", "dooq,dooq"):
        with pytest.raises(ConfigError, match=why):
            RunConfig(algorithm=algorithm)
    # with MAQL among them the nodes receive joint actions, of MAQL's trials only
    mixed = RunConfig(algorithm="dooq,maql,dql", trials=2)
    assert all(r.observes_joint for r in mixed.roles) and not any(r.observes_joint for r in both.roles)
    assert mixed.observes_joint.tolist() == [False, False, True, True, False, False]
    with pytest.raises(ConfigError, match="algorithm must be one of"):
        RunConfig(algorithm="dooq,nope")
