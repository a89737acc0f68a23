"""The baselines: Q-learning's update, MAQL's joint actions, SAQL's one move per step,
and who receives the joint action."""

import pickle
import random

import pytest
import zenoh
from test_loopback import RecordingBus

from agent_node.node import AgentNode
from env_server.server import EnvServer
from moomdp.agent import LearningAgent
from moomdp.component import serve
from moomdp.config import RunConfig
from moomdp.goldmine import EAST, Goldmine
from moomdp.protocol import TERMINAL, decode
from moomdp.qlearning import JointActionQLearning, QLearning
from orchestrator.orchestrator import Orchestrator


def test_q_learning_hand_computed_sequence():
    q = QLearning(3, random.Random(0), alpha=0.2, gamma=0.9)
    q.update("s1", 0, 10.0, None)
    assert q.value("s1", 0) == 2.0
    q.update("s1", 0, 10.0, None)
    assert q.value("s1", 0) == pytest.approx(3.6)
    q.update("s0", 1, 0.0, "s1")  # 0.2 * (0 + 0.9 * 3.6)
    assert q.value("s0", 1) == pytest.approx(0.648)
    q.update("s0", 1, 5.0, "s1")  # 0.648 + 0.2 * (5 + 3.24 - 0.648)
    assert q.value("s0", 1) == pytest.approx(2.1664)
    assert q.entries == 2 and q.greedy("s0") == 1


def test_maql_acts_on_its_part_of_the_greedy_joint_action():
    learners = [JointActionQLearning(5, 3, own, random.Random(own)) for own in range(3)]
    assert learners[0].joint_index((2, 3, 4)) == 2 * 25 + 3 * 5 + 4
    for learner in learners:
        learner.update("s", 69, 100.0, None)  # joint action (2, 3, 4) paid
        learner.update("s", 0, 50.0, None)  # (0, 0, 0) paid less
    assert [learner.act("s", explore=False) for learner in learners] == [2, 3, 4]


def test_maql_agent_learns_from_the_joint_action():
    config = RunConfig(algorithm="maql")
    codec = LearningAgent.codec(config)
    agent = LearningAgent(config, "miner-1", 0, codec)
    s0 = codec.encode({"miner": [(0, 0), (1, 1), (2, 2)], "gold": [(4, 4)] * 6})
    s1 = codec.encode({"miner": [(0, 1), (1, 1), (2, 2)], "gold": [(-1, -1)] * 6})
    agent.observe(0, 0, False, 0.0, 0, s0)
    agent.observe(0, 1, False, 100.0, TERMINAL, s1, joint=(0, 4, 1))
    assert agent.learner.value(agent.key(s0), 0 * 25 + 4 * 5 + 1) == 20.0
    assert agent.learner.entries == 1


def test_saql_moves_one_miner_per_step():
    config = RunConfig(algorithm="saql")
    (role,) = config.roles
    assert role.id == "saql" and role.n_actions == 15
    assert role.moves(7) == (1, 2) and role.moves(14) == (2, 4)
    domain = Goldmine(config.spec)
    s = {"miner": [[1, 1], [2, 2], [3, 3]], "gold": [[4, 4]]}
    domain.step(s, [None, EAST, None])
    assert s["miner"] == [[1, 1], [3, 2], [3, 3]]


@pytest.mark.parametrize("algorithm", ["dooq", "dql", "maql", "saql"])
def test_only_maql_nodes_receive_the_joint_action(algorithm):
    bus = RecordingBus()
    config = RunConfig(run_id="t", algorithm=algorithm, trials=1, episodes=10, eval_every=5)
    env = EnvServer(bus, "t")
    nodes = [AgentNode(bus, "t", a) for a in config.agent_ids]
    serve(bus, [Orchestrator(bus, config), env, *nodes])
    keys = {key.rsplit("/", 1)[-1] for owner, key, _ in bus.deliveries if owner in nodes}
    assert keys == (
        {"config", "control", "state", "joint"} if algorithm == "maql" else {"config", "control", "state"}
    )
    actions = zenoh.KeyExpr("moomdp/t/action/**")
    assert not any(zenoh.KeyExpr(e).intersects(actions) for owner, e in bus.subscriptions if owner in nodes)
    if algorithm == "saql":  # between two steps of an episode, one miner at most has moved
        states = [
            decode(p, "state", "t")
            for owner, key, p in bus.deliveries
            if owner is nodes[0] and key == "moomdp/t/state"
        ]
        entries = [m["trials"][0] for m in states if m["trials"]]
        moved = [
            sum(a != b for a, b in zip(x[6]["miner"], y[6]["miner"]))
            for x, y in zip(entries, entries[1:])
            if y[2] == x[2] + 1
        ]
        assert max(moved) == 1 and len(moved) > 100


def test_q_learning_breaks_ties_among_stored_and_unstored_zeros_alike():
    q = QLearning(4, random.Random(3))
    q.update("s", 2, 0.0, None)  # stored, but still 0: it ties with the three never updated
    draws = random.Random(3)
    assert [q.greedy("s") for _ in range(20)] == [draws.randrange(4) for _ in range(20)]
    q.update("s", 1, 1.0, None)
    assert q.greedy("s") == 1 and q.entries == 2


def test_q_learning_snapshot_survives_pickling_and_resumes_exactly():
    a = JointActionQLearning(5, 3, 1, random.Random(7))
    for step in range(200):
        a.update(step % 9, (step * 7) % 125, float(step % 3), (step + 1) % 9)
        a.act(step % 9, explore=True)
    b = JointActionQLearning(5, 3, 1, random.Random(0))
    b.restore(pickle.loads(pickle.dumps(a.snapshot())))
    assert b.table == a.table and b.entries == a.entries
    assert [b.act(s, explore=True) for s in range(9)] == [a.act(s, explore=True) for s in range(9)]
