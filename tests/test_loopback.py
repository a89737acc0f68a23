"""The components on the in-process bus: determinism, batching, what agents receive,
and rejection of malformed messages on every topic."""

import logging
import re
import time

import msgpack
import pytest
import zenoh

from moomdp.app.launch import run_loopback
from moomdp.core.config import RunConfig
from moomdp.core.protocol import STATE_COLUMNS, Keys, ProtocolError, column_bytes, columns, decode, encode
from moomdp.runtime.agent_node import AgentNode
from moomdp.runtime.bus import LoopbackBus
from moomdp.runtime.component import Component, RunError, serve
from moomdp.runtime.env_server import HEARTBEAT, EnvServer
from moomdp.runtime.orchestrator import Orchestrator

CONFIG = RunConfig(run_id="t", trials=3, episodes=60, eval_every=20, seed=5)


@pytest.fixture(scope="module")
def reference_rows():
    return run_loopback(CONFIG).rows


def test_rows_are_one_per_evaluation(reference_rows):
    assert [(r.trial, r.episode) for r in reference_rows] == [(t, e) for t in range(3) for e in (20, 40, 60)]
    assert all(r.algorithm == "dooq" and 0 < r.steps <= 500 for r in reference_rows)
    # Q-tables only grow during a trial
    for t in range(3):
        sizes = [r.qtable_entries for r in reference_rows if r.trial == t]
        assert sizes == sorted(sizes) and sizes[0] > 0


def test_same_seed_same_rows_for_every_batch_size(reference_rows):
    for k in (1, 2):
        assert run_loopback(RunConfig(**{**CONFIG.to_dict(), "parallel_trials": k})).rows == reference_rows


def test_another_seed_gives_other_rows(reference_rows):
    assert run_loopback(RunConfig(**{**CONFIG.to_dict(), "seed": 6})).rows != reference_rows


def test_dql_runs_and_differs_and_its_agents_say_when_their_tables_grew(reference_rows, caplog):
    caplog.set_level(logging.INFO)
    rows = run_loopback(RunConfig(**{**CONFIG.to_dict(), "algorithm": "dql"})).rows
    assert len(rows) == len(reference_rows) and rows != reference_rows
    growths = {agent: [] for agent in CONFIG.agent_ids}
    for record in caplog.records:
        if grew := re.match(r"its dql Q-tables grew to (\d+) rows in tick (\d+),", record.getMessage()):
            growths[record.name.removeprefix("moomdp.")].append(grew.groups())
    # DQL's agents index the same concrete states, so their tables grow at the same ticks
    (same,) = {tuple(agent) for agent in growths.values()}
    assert [int(rows) for rows, _ in same] == [2048, 3072, 4608, 6912, 10368, 15552, 23328, 34992]


class RecordingBus(LoopbackBus):
    """Notes every subscription and every delivery, per subscribing component."""

    def __init__(self):
        super().__init__()
        self.subscriptions, self.deliveries = [], []

    def subscribe(self, key_expr, handler, stream=False):
        owner = handler.__self__
        self.subscriptions.append((owner, key_expr))

        def recording(key, payload):
            self.deliveries.append((owner, key, payload))
            handler(key, payload)

        super().subscribe(key_expr, recording, stream)


def test_agent_nodes_never_receive_actions():
    bus = RecordingBus()
    config = RunConfig(run_id="t", trials=1, episodes=20, eval_every=10)
    comps = [Orchestrator(bus, config), EnvServer(bus, "t")]
    comps += [AgentNode(bus, "t", a) for a in config.agent_ids]
    serve(bus, comps)
    agents = set(comps[2:])
    actions = zenoh.KeyExpr(Keys("t").root + "/action/**")
    agent_exprs = [expr for owner, expr in bus.subscriptions if owner in agents]
    assert len(agent_exprs) == 3 * 3
    assert not any(zenoh.KeyExpr(e).intersects(actions) for e in agent_exprs)
    received = [(key, msgpack.unpackb(p)) for owner, key, p in bus.deliveries if owner in agents]
    assert {key.rsplit("/", 1)[1] for key, _ in received} == {"config", "control", "state"}
    assert all(msg["kind"] != "action" and "action" not in msg and "joint" not in msg for _, msg in received)
    # while the env server did get every agent's actions
    env_keys = {key for owner, key, _ in bus.deliveries if owner is comps[1]}
    assert {f"moomdp/t/action/miner-{i}" for i in range(3)} <= env_keys


class Saboteur(Component):
    """Publishes malformed and stale messages on every key of the run, after every
    fifth state message, so each component sees them in the middle of its work."""

    finished = True

    def __init__(self, bus, keys):
        self.bus, self.keys, self.sent, self.own = bus, keys, 0, set()
        bus.subscribe(keys.state, self.on_state)

    def on_state(self, key, payload):
        try:
            msg = decode(payload, "state", self.keys.run_id)
            tick, entries = msg["tick"], columns(msg, STATE_COLUMNS)
            n = len(entries["trial"])
            if payload in self.own or not n or tick % 5:
                return
        except (ProtocolError, KeyError):
            return
        first = {name: column[:1] for name, column in entries.items()}
        objects = {name: data[: len(data) // n] for name, data in msg["objects"].items()}

        def state(tick_, run="t", objects_=objects, **changes):
            fields = column_bytes(STATE_COLUMNS, **{**first, **changes})
            return encode("state", run, tick=tick_, objects=objects_, **fields)

        bad = {
            "random bytes": b"\x93\xff\x00garbage",
            "not msgpack map": msgpack.packb([1, 2, 3]),
            "wrong schema": msgpack.packb({"v": 1, "kind": "state", "run": "t"}),
            "foreign run": state(tick + 1, run="other"),
            "wrong types": encode("state", "t", tick="x", trial=5),
            "truncated": payload[: len(payload) // 2],
        }
        off_grid = {**objects, "miner": b"\xff" * len(objects["miner"])}

        def action(tick_, actions, entries=bytes(4 * n)):
            return encode("action", "t", agent="miner-0", tick=tick_, actions=actions, entries=entries)

        hostile = {
            self.keys.action("miner-0"): [
                action(tick - 1, bytes(n)),  # stale
                action(tick, bytes([77] * n)),  # out of range
                action(tick, bytes(n + 1), bytes(4 * (n + 1))),  # another set of entries
                action(tick, [0] * n),  # actions not a byte string
                # the key and the agent disagree
                encode("action", "t", agent="miner-1", tick=tick, actions=b"", entries=b""),
            ],
            self.keys.action("miner-9"): [
                encode("action", "t", agent="miner-9", tick=tick, actions=bytes(n), entries=bytes(4 * n))
            ],
            self.keys.state: [
                state(tick),  # stale: already seen
                state(tick + 10**6, trial=[99]),  # unknown trial
                state(tick + 10**6, step=first["step"] + 5),  # out of sequence
                state(tick + 10**6, objects_=off_grid, step=first["step"] + 1),  # the next step, off the grid
            ],
            self.keys.episodes: [
                encode("episodes", "t", trials=[[0, 0, 0, 0]]),  # out of order or finished
                encode("episodes", "t", trials=[[7, 0, 0, 0]]),  # no such trial
            ],
            self.keys.result: [encode("result", "t", trials=[[0, 999, 1, 1.0, 1.0, 1.0]])],
            self.keys.ready("miner-7"): [encode("ready", "t", role="agent", id="miner-7", config="x")],
            self.keys.control: [encode("control", "t", cmd="explode")],
            self.keys.config: [encode("config", "t", config={"trials": -1})],
        }
        for k in hostile:
            for payload_ in [*bad.values(), *hostile[k]]:
                self.own.add(payload_)
                self.bus.publish(k, payload_)
                self.sent += 1


def test_malformed_messages_on_every_topic_are_counted_and_change_nothing(reference_rows):
    bus = LoopbackBus()
    orch = Orchestrator(bus, CONFIG)
    env = EnvServer(bus, "t")
    saboteur = Saboteur(bus, Keys("t"))  # before the agents: its actions come first
    agents = [AgentNode(bus, "t", a) for a in CONFIG.agent_ids]
    serve(bus, [orch, env, *agents, saboteur])
    assert orch.rows == reference_rows
    rejected = orch.rejections.total + env.rejections.total + sum(a.rejections.total for a in agents)
    assert saboteur.sent > 5_000
    # each component drops everything aimed at it (agents also see the state garbage)
    assert env.rejections.counts[("moomdp/t/action/miner-9", "unknown agent")] > 0
    assert env.rejections.counts[("moomdp/t/action/miner-0", "stale tick")] > 0
    assert env.rejections.counts[("moomdp/t/action/miner-0", "action out of range")] > 0
    assert env.rejections.counts[("moomdp/t/action/miner-0", "entries do not match the tick")] > 0
    assert env.rejections.counts[("moomdp/t/action/miner-0", "bad field actions")] > 0
    assert agents[0].rejections.counts[("moomdp/t/state", "bad miner objects")] > 0
    assert agents[0].rejections.counts[("moomdp/t/state", "foreign run")] > 0
    assert agents[0].rejections.counts[("moomdp/t/state", "step out of sequence")] > 0
    assert orch.rejections.counts[("moomdp/t/result", "unexpected episode")] > 0
    assert orch.rejections.counts[("moomdp/t/ready/miner-7", "not a component of this run")] > 0
    assert rejected > saboteur.sent  # garbage on shared keys reaches several components
    # and every component's counts reach the run's summary
    summary = orch.summary()["rejected_messages"]
    assert set(summary) == {"orchestrator", "env-server", "miner-0", "miner-1", "miner-2"}
    assert sum(summary["env-server"].values()) == env.rejections.total


def test_a_component_that_leaves_ends_the_run_naming_it():
    bus = LoopbackBus()
    # long enough to outlast the orchestrator's grace after a departure many times over
    config = RunConfig(run_id="t", trials=1, episodes=1000)
    orch = Orchestrator(bus, config)
    env = EnvServer(bus, "t")
    agents = [AgentNode(bus, "t", a) for a in config.agent_ids]

    class Killer(Component):
        finished = True

        def __init__(self):
            bus.subscribe(Keys("t").state, self.on_state)

        def on_state(self, key, payload):
            if decode(payload, "state", "t")["tick"] == 100:
                agents[1].token.undeclare()

    Killer()
    with pytest.raises(RunError, match=r"miner-1 \(agent\) left the run"):
        serve(bus, [orch, env, *agents])


def test_missing_component_times_out_naming_it():
    bus = LoopbackBus()
    config = RunConfig(run_id="t", trials=1, episodes=5)
    comps = [Orchestrator(bus, config, timeout=0.3), EnvServer(bus, "t")]
    comps += [AgentNode(bus, "t", a) for a in config.agent_ids[:2]]
    with pytest.raises(RunError, match=r"waiting for miner-2 \(agent\) to join run t"):
        serve(bus, comps)


@pytest.mark.parametrize("parallel", [0, 4])
def test_learners_in_one_run_give_the_rows_of_each_run_alone(parallel):
    """Their trials share ticks and nodes, yet each sees its own κ, learner and
    generators; with 4 trials in flight of 6, messages mix the three."""
    common = dict(run_id="t", trials=2, episodes=60, eval_every=20, seed=5, parallel_trials=parallel)
    together = run_loopback(RunConfig(algorithm="dooq,dql,maql", **common))
    algorithms = ("dooq", "dql", "maql")
    alone = [run_loopback(RunConfig(algorithm=a, **common)) for a in algorithms]
    assert sorted(together.rows) == sorted(row for o in alone for row in o.rows)
    assert {r.algorithm for r in together.rows} == set(algorithms)
    each = [(a, o.summary()["trial_steps"]) for a, o in zip(algorithms, alone)]
    expected = {f"{a}/{t}": n for a, steps in each for t, n in steps.items()}
    assert together.summary()["trial_steps"] == expected


def test_a_run_with_maql_sends_the_joint_actions_of_its_trials_only():
    bus = RecordingBus()
    config = RunConfig(run_id="t", algorithm="dooq,maql", trials=1, episodes=20, eval_every=10)
    comps = [Orchestrator(bus, config), EnvServer(bus, "t")]
    comps += [AgentNode(bus, "t", a) for a in config.agent_ids]
    serve(bus, comps)
    node = comps[2]
    states = [decode(p, "state", "t") for owner, key, p in bus.deliveries if owner is node and "state" in key]
    both = 0
    for msg in states:
        trials = columns(msg, STATE_COLUMNS)["trial"].tolist()
        assert len(msg["joint"]) == 3 * trials.count(1)  # trial 1 on the wire is MAQL's trial 0
        both += trials.count(0) == trials.count(1) == 1
    assert both > 100


def test_a_tick_that_one_learner_of_a_node_refuses_changes_none_of_them():
    """An entry of MAQL's trial out of sequence after a good one of DOO-Q's: the node
    refuses the tick, and DOO-Q's learner has not learned or drawn from it."""
    config = RunConfig(run_id="t", algorithm="dooq,maql", trials=1)
    keys = Keys("t")

    def answer(*ticks):
        bus = LoopbackBus()
        node = AgentNode(bus, "t", "miner-0")
        node.configure(config)
        node.config = config
        answers = []
        bus.subscribe(keys.action("miner-0"), lambda _, msg: answers.append(decode(msg, "action", "t")))
        for tick, steps in enumerate(ticks, 1):
            entries = column_bytes(
                STATE_COLUMNS, trial=[0, 1], episode=[0, 0], step=steps, evaluation=[0, 0], reward=[0.0, 0.0],
                done=[0, 0],
            )  # fmt: skip
            objects = {"miner": bytes(range(6)), "gold": bytes(range(12))}
            state = encode("state", "t", tick=tick, objects=objects, joint=bytes(3), **entries)
            bus.publish(keys.state, state)
            bus.dispatch(0.0)
        return node, answers

    refused, answers = answer([0, 5], [0, 0])
    fresh, expected = answer([0, 0])
    assert refused.rejections.counts == {(keys.state, "step out of sequence"): 1}
    assert [a["actions"] for a in answers] == [a["actions"] for a in expected]
    counts = [[a.table.counts.tolist() for a in node.agents] for node in (refused, fresh)]
    assert counts[0] == counts[1]


def test_learning_cap_truncates_learning_episodes():
    config = RunConfig(run_id="t", trials=2, episodes=20, eval_every=10, learn_cap=3, seed=1)
    orch = run_loopback(config)
    assert orch.episodes_done == 2 * 22
    for trial in (0, 1):  # every learning episode cut at 3
        evaluations = sum(r.steps for r in orch.rows if r.trial == trial)
        assert orch.summary()["trial_steps"][str(trial)] == 20 * 3 + evaluations


def test_a_component_of_another_schema_or_configuration_is_named_when_refused():
    bus = LoopbackBus()
    config = RunConfig(run_id="t", trials=1, episodes=5)
    comps = [Orchestrator(bus, config, timeout=0.5), EnvServer(bus, "t"), AgentNode(bus, "t", "miner-0")]
    keys = Keys("t")
    bus.publish(keys.ready("miner-1"), msgpack.packb({"v": 1, "kind": "ready", "run": "t", "id": "miner-1"}))
    bus.publish(
        keys.ready("miner-2"), encode("ready", "t", role="agent", id="miner-2", config="0123456789abcdef")
    )
    with pytest.raises(RunError) as err:
        serve(bus, comps)
    assert "miner-1 (agent; it speaks schema version 1)" in str(err.value)
    assert "miner-2 (agent; it runs another configuration)" in str(err.value)


def test_an_episode_longer_than_the_timeout_keeps_the_run_alive():
    """The env server's heartbeat, not an episode's end, is what the orchestrator's
    timeout waits for: a long episode is not a dead server."""
    bus = LoopbackBus()
    config = RunConfig(run_id="t", trials=1, episodes=5)
    orch = Orchestrator(bus, config, timeout=HEARTBEAT + 0.2)
    env = EnvServer(bus, "t")
    comps = [orch, env, *(AgentNode(bus, "t", a) for a in config.agent_ids)]
    while not (len(env.in_tick) and env.envs.step[0] >= 3):  # into the first episode
        bus.dispatch(0.01, limit=1)
        for c in comps:
            c.tick(time.monotonic())
    time.sleep(HEARTBEAT + 0.3)  # the episode goes on past the orchestrator's timeout
    env.tick(time.monotonic())
    while bus.dispatch(0.01, limit=1) and env.envs.step[0] < 6:
        pass
    orch.tick(time.monotonic())  # raised "no episode result" before the heartbeat
    assert orch.episodes_done == 0 and not orch.finished


def test_a_trial_starts_its_next_episode_in_the_tick_after_its_last():
    """The orchestrator hands each trial's next episode out in advance, so a trial whose
    episode ends is back in the very next state message, at step 0 of the next one."""
    bus = RecordingBus()
    config = RunConfig(run_id="t", trials=2, episodes=30, eval_every=10)
    env = EnvServer(bus, "t")
    agent = AgentNode(bus, "t", "miner-0")
    serve(
        bus, [Orchestrator(bus, config), env, agent, *(AgentNode(bus, "t", a) for a in config.agent_ids[1:])]
    )
    ticks = [
        columns(decode(p, "state", "t"), STATE_COLUMNS)
        for owner, key, p in bus.deliveries
        if owner is agent and key == "moomdp/t/state"
    ]
    follows = 0
    for now, after in zip(ticks, ticks[1:]):
        for trial, episode, done in zip(now["trial"], now["episode"], now["done"]):
            if done and episode + 1 < 30 + 3:  # 30 learning episodes and 3 evaluations
                (i,) = (after["trial"] == trial).nonzero()[0]
                assert (after["episode"][i], after["step"][i]) == (episode + 1, 0)
                follows += 1
    assert follows == 2 * (30 + 3 - 1)


def test_the_env_server_takes_one_episode_ahead_at_most():
    bus = LoopbackBus()
    env = EnvServer(bus, "t")
    bus.publish("moomdp/t/config", encode("config", "t", config=RunConfig(run_id="t", trials=2).to_dict()))
    bus.dispatch(0.1)

    def episodes(*commands):
        bus.publish("moomdp/t/episodes", encode("episodes", "t", trials=[list(c) for c in commands]))
        bus.dispatch(0.1)

    episodes((0, 0, 0, 0), (0, 1, 0, 0), (0, 2, 0, 0))  # two ahead: refused as a whole
    assert not env.active and env.rejections.counts[("moomdp/t/episodes", "episode out of order")] == 1
    episodes((0, 0, 0, 0), (0, 1, 1, 0), (1, 0, 0, 7))
    assert set(env.active) == {0, 1} and env.queued == {0: (1, True, 0, 0)}
    episodes((0, 2, 0, 0))  # trial 0 already has its next episode
    episodes((1, 2, 0, 0))  # trial 1's next is episode 1
    assert env.rejections.counts[("moomdp/t/episodes", "episode out of order")] == 3
    assert env.queued == {0: (1, True, 0, 0)}


@pytest.mark.parametrize("routes", [False, True])
def test_a_component_that_routes_stays_until_the_orchestrator_has_left(routes):
    """Its session is the others' router: leaving at the stop could cut them off from
    the stop itself, so it waits for the orchestrator, which leaves last."""
    bus = LoopbackBus()
    bus.routes = routes
    config = RunConfig(run_id="t", trials=1, episodes=20, eval_every=10)
    env = EnvServer(bus, "t")
    serve(bus, [Orchestrator(bus, config), *(AgentNode(bus, "t", a) for a in config.agent_ids)])
    assert env.finished is not routes
    bus._withdraw(Keys("t").alive("orchestrator", "orchestrator"))  # its session closes
    bus.dispatch(0.0)
    assert env.finished


class LosingBus(LoopbackBus):
    """Loses the ``nth`` message published on ``key`` (with ``after``, that one and every
    one after it), for every subscriber."""

    def __init__(self, key: str, nth: int, after: bool = False) -> None:
        super().__init__()
        self.key, self.nth, self.after, self.seen = key, nth, after, 0

    def publish(self, key: str, payload: bytes, droppable: bool = False) -> None:
        if key == self.key:
            self.seen += 1
            if self.seen == self.nth or (self.after and self.seen > self.nth):
                return
        super().publish(key, payload, droppable)


@pytest.mark.parametrize(
    ("lost", "silent", "answered"),
    [("state", "miner-0, miner-1, miner-2", 0), ("action/miner-1", "miner-1", 3)],
)
def test_a_lost_step_message_is_sent_again_and_changes_nothing(
    reference_rows, lost, silent, answered, caplog
):
    bus = LosingBus(f"moomdp/t/{lost}", nth=50)
    orch, env = Orchestrator(bus, CONFIG), EnvServer(bus, "t")
    agents = [AgentNode(bus, "t", a) for a in CONFIG.agent_ids]
    serve(bus, [orch, env, *agents])
    assert orch.rows == reference_rows
    assert caplog.text.count("sending its state again") == 1
    assert f"no action from {silent} for tick 50 in 1 s; sending its state again" in caplog.text
    assert re.search(r"every action of tick 50 in, 1\.\d s after its state", caplog.text)
    # the agents that had answered say so: which way the message was lost shows in their logs
    assert caplog.text.count("the state of tick 50 came again; answering it again") == answered
    assert env.rejections.total == 0 and not any(a.rejections.total for a in agents)


def test_a_tick_without_answers_is_sent_again_ever_more_slowly_until_the_timeout(caplog):
    """A silent agent's tick goes out again after 1, 3 and 7 s: a pause that is only slow
    (a Q-table growing) is answered a few times, and a run whose agent is gone ends."""
    bus = LosingBus("moomdp/t/action/miner-1", nth=50, after=True)
    orch, env = Orchestrator(bus, CONFIG), EnvServer(bus, "t", timeout=8.0)
    agents = [AgentNode(bus, "t", a) for a in CONFIG.agent_ids]
    with pytest.raises(RunError, match="no action from miner-1 for tick 50 within 8 s"):
        serve(bus, [orch, env, *agents])
    resent = re.findall(r"no action from miner-1 for tick 50 in (\d+) s; sending its state", caplog.text)
    assert resent == ["1", "3", "7"]
    assert caplog.text.count("the state of tick 50 came again; answering it again") == 3 * 3
