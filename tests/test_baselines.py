"""The baselines: Q-learning's update, MAQL's joint actions, SAQL's one move per step,
and who receives the joint action."""

import pickle
import random

import numpy as np
import pytest
import zenoh
from learners import observe, rows, stream
from test_loopback import RecordingBus

from moomdp.core.config import RunConfig
from moomdp.core.protocol import ACTION_COLUMNS, RUNNING, STATE_COLUMNS, TERMINAL, TRUNCATED, columns, decode
from moomdp.core.schedule import trial_schedule
from moomdp.domains.goldmine import EXAMPLE_START
from moomdp.domains.goldmine.rules import EAST, GET_GOLD
from moomdp.learners import listed, qlearning
from moomdp.learners.agent import LearningAgent
from moomdp.runtime.agent_node import AgentNode
from moomdp.runtime.component import serve
from moomdp.runtime.env_server import EnvServer
from moomdp.runtime.episode import Environments
from moomdp.runtime.orchestrator import Orchestrator


def test_q_learning_hand_computed_sequence():
    q, _, _ = rows(2, 3)
    s0, s1 = 0, 1
    entries = 0

    def update(row, action, reward, following):
        nonlocal entries
        target = reward if following is None else reward + 0.9 * qlearning.max_value(q, following)
        entries += qlearning.update(q, row, action, target, 0.2)

    update(s1, 0, 10.0, None)
    assert q[s1, 0] == 2.0
    update(s1, 0, 10.0, None)
    assert q[s1, 0] == pytest.approx(3.6)
    update(s0, 1, 0.0, s1)  # 0.2 * (0 + 0.9 * 3.6)
    assert q[s0, 1] == pytest.approx(0.648)
    update(s0, 1, 5.0, s1)  # 0.648 + 0.2 * (5 + 3.24 - 0.648)
    assert q[s0, 1] == pytest.approx(2.1664)
    mt, pos = stream(0)
    assert entries == 2 and qlearning.greedy(q, s0, mt, pos, 0) == 1


def test_maql_acts_on_its_part_of_the_greedy_joint_action():
    q, _, _ = rows(1, 125)
    qlearning.update(q, 0, 2 * 25 + 3 * 5 + 4, 100.0, 0.2)  # joint action (2, 3, 4) paid
    qlearning.update(q, 0, 0, 50.0, 0.2)  # (0, 0, 0) paid less
    mt, pos = stream(0)
    assert [qlearning.act(q, 0, False, 0.1, 5, 5 ** (2 - own), mt, pos, 0) for own in range(3)] == [2, 3, 4]


def test_maql_agent_learns_from_the_joint_action():
    config = RunConfig(algorithm="maql")
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "miner-1")
    s0 = codec.code({"miner": [(0, 0), (1, 1), (2, 2)], "gold": [(4, 4)] * 6})
    s1 = codec.code({"miner": [(0, 1), (1, 1), (2, 2)], "gold": [(-1, -1)] * 6})
    observe(agent, 0, 0, False, 0.0, 0, s0)
    observe(agent, 0, 1, False, 100.0, TERMINAL, s1, joint=(0, 4, 1))
    assert agent.value(0, agent.key(s0), 0 * 25 + 4 * 5 + 1) == 20.0
    assert agent.table.entries[0] == 1


def test_saql_moves_one_miner_per_step():
    config = RunConfig(algorithm="saql")
    (role,) = config.roles
    assert role.id == "saql" and role.n_actions == 15
    assert role.moves(7) == ((1, 2),) and role.moves(14) == ((2, 4),)
    domain = config.domain_model.mdp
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
    assert keys == {"config", "control", "state"}
    sent = [decode(p, "state", "t") for o, k, p in bus.deliveries if o is nodes[0] and k.endswith("/state")]
    assert all(("joint" in m) == (algorithm == "maql") for m in sent) and len(sent) > 50
    if algorithm == "maql":  # each entry's u_{k-1}: what the agents answered to its last state
        answers = {}  # (tick, agent) -> actions, in the tick's entry order
        for owner, key, p in bus.deliveries:
            if owner is env and "/action/" in key:
                m = decode(p, "action", "t")
                answers[m["tick"], m["agent"]] = columns(m, ACTION_COLUMNS)["actions"]
        trials_of = {m["tick"]: columns(m, STATE_COLUMNS)["trial"].tolist() for m in sent}
        checked = 0
        for m in sent:
            e, tick = columns(m, STATE_COLUMNS), m["tick"]
            u = np.frombuffer(m["joint"], np.uint8).reshape(-1, 3)
            for i, (trial, step) in enumerate(zip(e["trial"].tolist(), e["step"].tolist())):
                if step:
                    j = trials_of[tick - 1].index(trial)
                    assert u[i].tolist() == [answers[tick - 1, a][j] for a in config.agent_ids]
                    checked += 1
        assert checked > 50
    actions = zenoh.KeyExpr("moomdp/t/action/**")
    assert not any(zenoh.KeyExpr(e).intersects(actions) for owner, e in bus.subscriptions if owner in nodes)
    if algorithm == "saql":  # between two steps of an episode, one miner at most has moved
        states = [
            decode(p, "state", "t")
            for owner, key, p in bus.deliveries
            if owner is nodes[0] and key == "moomdp/t/state"
        ]
        steps = [(columns(m, STATE_COLUMNS)["step"][0], m["objects"]["miner"]) for m in states]
        moved = [
            sum(a != b for a, b in zip(x, y)) for (k, x), (k1, y) in zip(steps, steps[1:]) if k1 == k + 1
        ]
        assert max(moved) == 1 and len(moved) > 100


def test_q_learning_breaks_ties_among_stored_and_unstored_zeros_alike():
    q, _, _ = rows(1, 4)
    assert (
        qlearning.update(q, 0, 2, 0.0, 0.2) == 1
    )  # stored, but still 0: it ties with the three never updated
    mt, pos = stream(3)
    draws = random.Random(3)
    assert [qlearning.greedy(q, 0, mt, pos, 0) for _ in range(20)] == [draws.randrange(4) for _ in range(20)]
    qlearning.update(q, 0, 1, 1.0, 0.2)
    assert qlearning.greedy(q, 0, mt, pos, 0) == 1


def test_q_learning_snapshot_survives_pickling_and_resumes_exactly():
    config = RunConfig(algorithm="maql", trials=1)
    codec = config.domain_model.codec()
    rng = random.Random(7)
    states = [codec.code(config.domain_model.mdp.base_state(rng)) for _ in range(9)]
    a = LearningAgent(config, "miner-1")
    for step in range(200):
        joint = [rng.randrange(5) for _ in range(3)]
        observe(a, 0, step, False, float(step % 3), RUNNING, states[step % 9], joint=joint)
    b = LearningAgent(config, "miner-1")
    b.restore(0, pickle.loads(pickle.dumps(a.snapshot(0))))
    assert b.snapshot(0) == a.snapshot(0) and a.table.entries[0] > 50
    joint = (1, 2, 3)  # a checkpoint is taken between episodes: the next one follows
    assert [observe(b, 1, k, False, 1.0, RUNNING, s, joint) for k, s in enumerate(states)] == [
        observe(a, 1, k, False, 1.0, RUNNING, s, joint) for k, s in enumerate(states)
    ]


# MAQL as the original code keyed GetGold: by the piece (maql-actions-by-object)

BY_PIECE = {"preset": "bracis2016", "quirks": "maql-actions-by-object"}
PLAIN = 6  # bracis2016's actions; a label 6 + g is GetGold on piece g
AWAY = (4, 4)


def gold_on_first_miner(*pieces):
    """Gold with ``pieces`` on miner 0's cell (0, 0), the others away."""
    return [(0, 0) if g in pieces else AWAY for g in range(6)]


def test_maql_by_piece_learns_the_joint_action_with_the_lowest_piece_on_the_cell():
    config = RunConfig(algorithm="maql", domain_args=BY_PIECE)
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "miner-1")
    s0 = codec.code({"miner": [(0, 0), (1, 1), (2, 2)], "gold": gold_on_first_miner(2, 4)})
    s1 = codec.code({"miner": [(0, 0), (1, 2), (3, 2)], "gold": gold_on_first_miner(4)})
    observe(agent, 0, 0, False, 0.0, RUNNING, s0)
    # miner 0 took GetGold (piece 2), miner 1 north, miner 2 GetGold on nothing
    observe(agent, 0, 1, False, 10.0, TERMINAL, s1, joint=(GET_GOLD, 0, GET_GOLD))
    row = agent.table.row_values(agent.table.lookup(0, agent.key(s0)))
    labelled = ((PLAIN + 2) * 12 + 0) * 12 + GET_GOLD
    assert [u for u, v in enumerate(row) if v >= 0] == [labelled]
    assert row[labelled] == config.alpha * 10.0


def test_maql_by_piece_acts_only_on_joint_actions_that_fit_the_state():
    config = RunConfig(algorithm="maql", domain_args=BY_PIECE, epsilon=0.0)
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "miner-1")
    miners = [(0, 0), (1, 1), (2, 2)]
    s0 = codec.code({"miner": miners, "gold": gold_on_first_miner(2)})
    observe(agent, 0, 0, False, 0.0, RUNNING, s0)
    observe(agent, 0, 1, False, 10.0, TERMINAL, s0, joint=(GET_GOLD, EAST, 0))
    greedy = {observe(agent, 1, k, True, 0.0, RUNNING, s0) for k in range(20)}
    assert greedy == {EAST}  # its part of the one joint action of value above 0
    # the same abstract state with piece 3 on the cell instead of 2: that entry does not fit
    other = codec.code({"miner": miners, "gold": gold_on_first_miner(3)})
    assert agent.key(other) == agent.key(s0)
    assert len({observe(agent, 2, k, True, 0.0, RUNNING, other) for k in range(40)}) > 1
    # without the quirk one entry serves every piece
    config = RunConfig(algorithm="maql", domain_args={"preset": "bracis2016"}, epsilon=0.0)
    plain = LearningAgent(config, "miner-1")
    observe(plain, 0, 0, False, 0.0, RUNNING, s0)
    observe(plain, 0, 1, False, 10.0, TERMINAL, s0, joint=(GET_GOLD, EAST, 0))
    assert {observe(plain, 1, k, True, 0.0, RUNNING, other) for k in range(20)} == {EAST}


def test_maql_by_piece_is_refused_where_no_action_targets_an_object():
    from moomdp.core.algorithms import unsupported
    from moomdp.domains.pursuit import Pursuit

    domain = Pursuit()
    domain.quirks = frozenset({"maql-actions-by-object"})
    assert unsupported("maql", domain) == (
        "domain pursuit: maql-actions-by-object needs a targeted action (Domain.targeted)"
    )
    with pytest.raises(ValueError, match="quirks must be among"):
        RunConfig(algorithm="maql", domain_args={"quirks": "maql-actions-by-piece"})
    with pytest.raises(ValueError, match="fixed-start is a state of the 5x5 grid"):
        RunConfig(algorithm="saql", domain_args={"quirks": "fixed-start", "grid": 6})


# SAQL as the original single-agent code ran it (fixed-start, saql-updates-by-name)

ORIGINAL_SAQL = {"quirks": "fixed-start,saql-updates-by-name"}


def test_fixed_start_is_the_original_example_state_every_trial_and_episode():
    domain = RunConfig(domain_args=ORIGINAL_SAQL).domain_model
    for seed in range(3):
        rng = random.Random(seed)
        base = domain.base_state(rng)
        assert base == EXAMPLE_START
        assert [domain.episode_start(base, rng) for _ in range(3)] == [EXAMPLE_START] * 3


def test_saql_by_name_updates_the_first_miner_that_can_make_the_move():
    config = RunConfig(algorithm="saql", domain_args=ORIGINAL_SAQL, epsilon=1.0)
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "saql")
    s = codec.code(EXAMPLE_START)  # miners at (0, 1), (1, 3), (4, 1); no gold under any
    # (miner, move) pairs as miner * 5 + move (N, S, E, W): the moves into no wall
    available = {0, 1, 2, 6, 7, 8, 10, 11, 13}
    # a north, south or east by anyone is miner 0's; miner 0 cannot go west, miner 1 can
    named = {0: 0, 1: 1, 2: 2, 3: 1 * 5 + 3}
    sent, updated = [], []
    action = observe(agent, 0, 0, False, 0.0, RUNNING, s)
    for k in range(1, 60):
        before = np.array(agent.table.row_values(agent.table.lookup(0, agent.key(s))))
        sent.append(action)
        action = observe(agent, 0, k, False, 1.0, RUNNING, s)
        after = np.array(agent.table.row_values(agent.table.lookup(0, agent.key(s))))
        (changed,) = np.flatnonzero(after != before)
        updated.append(int(changed))
    assert set(sent) == available
    assert updated == [named[u % 5] for u in sent]


def test_saql_by_name_lists_getgold_once_per_piece_under_the_miner():
    config = RunConfig(algorithm="saql", domain_args=ORIGINAL_SAQL)
    agent = LearningAgent(config, "saql")
    state = {"miner": [[0, 1], [2, 2], [4, 1]], "gold": [[2, 2], [1, 4], [2, 2], [2, 0], [3, 3], [4, 2]]}
    objects = np.array([[c for cls in agent.codec.code(state).values() for c in cls]], np.uint16)
    settings = agent.settings
    where = (settings.target, 5, 0, settings.agents, settings.target_lo, settings.target_hi)
    counts = [listed.entries(objects, 0, pair, agent.available, agent.acts_on, where) for pair in range(15)]
    assert counts[0 * 5 + GET_GOLD] == 0 and counts[1 * 5 + GET_GOLD] == 2 and counts[2 * 5 + GET_GOLD] == 0
    assert counts[0 * 5 + 3] == 0 and counts[0 * 5 + 0] == 1  # miner 0 at (0, 1): no west, a north


@pytest.mark.parametrize(("quirks", "learns"), [("", False), ("maql-learns-in-evaluations", True)])
def test_maql_learns_in_evaluations_only_with_the_quirk(quirks, learns):
    config = RunConfig(algorithm="maql", domain_args={"preset": "bracis2016", "quirks": quirks}, epsilon=1.0)
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "miner-1")
    s = codec.code({"miner": [(0, 0), (1, 1), (2, 2)], "gold": gold_on_first_miner(2)})
    for k in range(20):
        observe(agent, 0, k, True, 0.0, RUNNING, s, joint=(0, 0, 0))
    observe(agent, 0, 20, True, 10.0, TERMINAL, s, joint=(GET_GOLD, EAST, 0))
    assert (agent.table.entries[0] > 0) == learns


@pytest.mark.parametrize("resumes", [False, True])
def test_a_learning_episode_after_an_evaluation_starts_where_it_stopped_only_with_the_quirk(resumes):
    quirks = "fixed-start,resume-after-evaluation" if resumes else "fixed-start"
    domain = RunConfig(domain_args={"quirks": quirks}).domain_model
    envs = Environments(domain, 0.9, 0, 0, 1, 1)
    envs.new_trial(0)
    envs.start(0, 0, True, 2)  # an evaluation capped at 2 steps
    north = np.full((1, 3), 0, np.int64)
    for _ in range(2):
        envs.act(np.arange(1), north)
    assert envs.done[0] == TRUNCATED
    stopped = envs.state(0)
    assert stopped != EXAMPLE_START
    snap = envs.snapshot(0)  # a checkpoint between the two keeps where it stopped
    again = Environments(domain, 0.9, 0, 0, 1, 1)
    again.restore(0, snap)
    for e in (envs, again):
        e.start(0, 1, False, 0)
        assert (e.state(0), e.done[0]) == (stopped if resumes else EXAMPLE_START, RUNNING)
    # an evaluation that ends in the terminal state: the learning episode after it starts
    # there, and so has ended before its first step
    envs.done[0] = TERMINAL
    envs.start(0, 2, True, 0)
    envs.act(np.arange(1), north)
    envs.done[0] = TERMINAL
    ended = envs.state(0)
    envs.start(0, 3, False, 0)
    assert (envs.state(0), envs.done[0]) == ((ended, TERMINAL) if resumes else (EXAMPLE_START, RUNNING))
    assert envs.step[0] == 0 and envs.episode[0] == 3


def test_the_original_schedule_evaluates_early_and_learns_nothing_after_a_terminal_evaluation():
    bus = RecordingBus()
    config = RunConfig(
        run_id="t", trials=2, episodes=100, eval_every=10, eval_early=True, eval_cap=200,
        domain_args={"quirks": "fixed-start,resume-after-evaluation"},
    )  # fmt: skip
    orchestrator = Orchestrator(bus, config)
    serve(bus, [orchestrator, EnvServer(bus, "t"), *(AgentNode(bus, "t", a) for a in config.agent_ids)])
    labels = [(t, e) for t in (0, 1) for e in range(10, 101, 10)]
    assert [(r.trial, r.episode) for r in orchestrator.rows] == labels
    steps = {}  # (trial, episode) -> its steps
    for owner, key, p in bus.deliveries:
        if owner is orchestrator and key.endswith("/result"):
            steps.update({(t, e): n for t, e, n, *_ in decode(p, "result", "t")["trials"]})
    schedule = trial_schedule(config)
    after = [(steps[t, e - 1], steps[t, e]) for t in (0, 1) for e in range(1, len(schedule))
             if schedule[e - 1].evaluation]  # fmt: skip
    assert len(after) == 20
    # ended in the terminal state: the next learning episode starts there, 0 steps; capped: it goes on
    assert all((n == 0) == (evaluated < 200) for evaluated, n in after)
    assert {evaluated < 200 for evaluated, _ in after} == {True, False}
