"""The compiled writers of the step messages write protocol.encode's bytes, and the
compiled readers give each message the Python reader's outcome: the same entries where
they read one, and where they do not, nothing read at all."""

import msgpack
import numpy as np
import pytest

from moomdp.app.launch import run_loopback
from moomdp.core import step_messages
from moomdp.core.config import RunConfig
from moomdp.core.protocol import STATE_COLUMNS, ProtocolError, column_bytes, encode, field
from moomdp.core.step_messages import TICK, UNREAD, AnswerSchema, StateSchema
from moomdp.runtime import env_server
from moomdp.runtime.agent_node import StateReader
from moomdp.runtime.bus import LoopbackBus
from moomdp.runtime.env_server import EnvServer
from moomdp.runtime.episode import Environments

RUN = "r1"
DOMAINS = {  # one of one-byte codes, one of two-byte codes (400 miner positions), another domain
    "goldmine": RunConfig(),
    "goldmine 20x20": RunConfig(domain_args={"grid": 20}),
    "predator-prey": RunConfig(domain="predator-prey"),
}


def message(codec, n: int, rng: np.random.Generator, tick: int = 7, **fields) -> bytes:
    """A state message of ``n`` random valid entries, as the env server writes one."""
    codes = {name: rng.integers(0, len(codec.values[name]), (n, k)) for name, k in codec.counts.items()}
    columns = column_bytes(
        STATE_COLUMNS, trial=rng.integers(0, 9, n), episode=rng.integers(0, 2**32, n),
        step=rng.integers(0, 2**32, n), evaluation=rng.integers(0, 2, n), reward=rng.random(n) * 100,
        done=rng.integers(0, 3, n),
    )  # fmt: skip
    return encode("state", RUN, tick=tick, objects=codec.pack(codes), **columns, **fields)


def python_read(payload: bytes, codec) -> tuple[int, tuple] | str:
    """(tick, entries) as an agent node reads them in Python, or its reason to reject."""
    StateReader.last = StateReader.last_entries = None
    try:
        msg = StateReader.message(payload, RUN)
        return field(msg, "tick", int), tuple(StateReader.entries(payload, msg, codec))
    except ProtocolError as exc:
        return exc.reason


def compiled_read(payload: bytes, schema: StateSchema) -> tuple[int, tuple] | None:
    """(tick, entries) as the compiled reader reads them, or None where it does not."""
    p = np.frombuffer(payload, np.uint8)
    spans = np.empty((len(schema.ends), 2), np.int64)
    n = step_messages.read(p, schema.names, schema.ends, schema.form, schema.classes, spans)
    return None if n == UNREAD else (int(spans[TICK, 0]), step_messages.entries(p, spans, schema.classes, n))


def same(a: tuple[int, tuple], b: tuple[int, tuple]) -> bool:
    arrays = zip(a[1], b[1], strict=True)
    return a[0] == b[0] and all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in arrays)


@pytest.mark.parametrize("domain", DOMAINS)
def test_the_writer_writes_what_encode_does(domain):
    codec = DOMAINS[domain].domain_model.codec()
    schema, rng, slots = StateSchema(RUN, codec), np.random.default_rng(4), 300
    codes = {name: rng.integers(0, len(codec.values[name]), (slots, k)) for name, k in codec.counts.items()}
    codes = {name: c.astype(codec.dtype[name]) for name, c in codes.items()}
    episode, step = rng.integers(0, 2**32, (2, slots))
    evaluation, done = rng.integers(0, 2, slots) == 1, rng.integers(0, 3, slots)
    reward = rng.random(slots) * 100
    by_class = tuple(c.view(np.uint8) for c in codes.values())
    last_joint = rng.integers(0, 5, (slots, 3)).astype(np.uint8)
    observes = rng.integers(0, 2, slots) == 1  # the slots whose entries carry their joint action
    for n in (0, 1, 70, 300):  # 300 entries: columns past 255 bytes, a longer bin head
        for tick in (1, 127, 128, 255, 256, 65_535, 65_536, 2**32 - 1, 2**32):  # each width of an int
            for with_joint in (False, True):
                at = rng.permutation(slots)[:n]
                out = np.zeros(schema.size(n, sum(c.shape[1] for c in by_class), 3 * n), np.uint8)
                trials = (at, 5, episode, step, evaluation, done, reward, by_class, last_joint, observes)
                pieces = (schema.pieces, schema.piece_ends, tick)
                length = step_messages.write(*pieces, *trials, with_joint, out)
                fields = column_bytes(
                    STATE_COLUMNS, trial=at + 5, episode=episode[at], step=step[at],
                    evaluation=evaluation[at], reward=reward[at], done=done[at],
                )  # fmt: skip
                if with_joint:
                    fields["joint"] = last_joint[at[observes[at]]].tobytes()
                objects = {name: c[at].tobytes() for name, c in codes.items()}
                assert out[:length].tobytes() == encode("state", RUN, tick=tick, objects=objects, **fields)


def test_the_answer_writer_writes_what_encode_does():
    answer, rng = AnswerSchema(RUN, "miner-1"), np.random.default_rng(5)
    for n in (0, 1, 70, 300):
        for tick in (1, 127, 128, 65_536, 2**32):
            actions = rng.integers(0, 255, n).astype(np.uint8)
            sizes = rng.integers(0, 2**32, n).astype(np.uint32)
            out = np.zeros(answer.size(n), np.uint8)
            length = step_messages.write_answer(answer.pieces, answer.piece_ends, tick, actions, sizes, out)
            expected = encode(
                "action", RUN, agent="miner-1", tick=tick, actions=actions.tobytes(), entries=sizes.tobytes()
            )
            assert out[:length].tobytes() == expected


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_message_the_env_server_writes_is_read_as_in_python(domain):
    codec = DOMAINS[domain].domain_model.codec()
    schema, rng = StateSchema(RUN, codec), np.random.default_rng(1)
    for n in (0, 1, 2, 70):
        for tick in (1, 200, 70_000, 2**40):
            payload = message(codec, n, rng, tick)
            got = compiled_read(payload, schema)
            assert got is not None and same(got, python_read(payload, codec))


def test_key_order_is_free_but_unknown_repeated_or_mistyped_fields_are_left_to_python():
    codec = DOMAINS["goldmine"].domain_model.codec()
    schema, rng = StateSchema(RUN, codec), np.random.default_rng(2)
    valid = msgpack.unpackb(message(codec, 3, rng))
    reordered = msgpack.packb(dict(reversed(valid.items())))
    assert same(compiled_read(reordered, schema), python_read(reordered, codec))
    others = {
        "an extra key": {**valid, "note": "x"},
        "another schema version": {**valid, "v": 4},
        "another kind": {**valid, "kind": "stat"},
        "another run": {**valid, "run": "r2"},
        "a negative tick": {**valid, "tick": -3},
        "a float tick": {**valid, "tick": 3.0},
        "a column as str": {**valid, "step": "abc"},
        "columns of two lengths": {**valid, "reward": valid["reward"][:8]},
        "a class missing": {**valid, "objects": {"miner": valid["objects"]["miner"]}},
        "an extra class": {**valid, "objects": {**valid["objects"], "rock": b"\0"}},
        "objects of another count": {**valid, "objects": {**valid["objects"], "gold": b"\0" * 4}},
    }
    for what, fields in others.items():
        payload = msgpack.packb(fields)
        assert compiled_read(payload, schema) is None, what
    whole = msgpack.packb(valid)
    assert compiled_read(whole + b"\0", schema) is None  # a second object after the map
    repeated = b"\x8c" + whole[1:] + msgpack.packb("tick") + msgpack.packb(8)  # tick twice
    assert compiled_read(repeated, schema) is None


def forgery(payload: bytes, rng: np.random.Generator) -> bytes:
    """``payload`` with one to three bytes changed."""
    forged = bytearray(payload)
    for at in rng.integers(0, len(payload), rng.integers(1, 4)):
        forged[at] = rng.integers(0, 256)
    return bytes(forged)


def test_forged_bytes_are_read_only_as_python_reads_them():
    codec = DOMAINS["goldmine"].domain_model.codec()
    schema, rng = StateSchema(RUN, codec), np.random.default_rng(3)
    payload = message(codec, 2, rng)
    for end in range(len(payload)):  # every truncation
        assert compiled_read(payload[:end], schema) is None
    read = 0
    for _ in range(3000):
        forged = forgery(payload, rng)
        got = compiled_read(forged, schema)
        if got is not None:
            assert same(got, python_read(forged, codec))
            read += 1
    assert 0 < read < 3000  # both outcomes were tried


def test_an_agent_with_one_built_in_learner_reads_its_ticks_in_the_compiled_call(monkeypatch):
    python_reads = []
    message = StateReader.message.__func__
    monkeypatch.setattr(StateReader, "message", classmethod(lambda *a: python_reads.append(1) or message(*a)))
    orchestrator = run_loopback(RunConfig(trials=1, episodes=3, eval_every=50, seed=1))
    assert orchestrator.summary()["env_steps"] > 100
    assert len(python_reads) == 3  # each agent's first tick, which sizes its answer's buffers


def env_in_a_tick(python_only: bool) -> EnvServer:
    """An env server in loopback whose first tick, of three Goldmine trials, is out; with
    ``python_only``, one that reads every answer in Python."""
    bus = LoopbackBus()
    env = EnvServer(bus, RUN)
    if python_only:
        env._take = lambda *args: False
    config = RunConfig(run_id=RUN, trials=3).to_dict()
    bus.publish(f"moomdp/{RUN}/config", encode("config", RUN, config=config))
    bus.dispatch(0.1)
    bus.publish(f"moomdp/{RUN}/episodes", encode("episodes", RUN, trials=[[t, 0, 0, 0] for t in range(3)]))
    bus.dispatch(0.1)
    assert env.tick_no == 1 and len(env.in_tick) == 3
    return env


def answer_outcome(env: EnvServer, key: str, payload: bytes) -> tuple:
    """What answer ``payload`` on ``key`` does to ``env``: its rejections, who has
    answered, and the answers' buffers; then forget the answer, to try the next."""
    env.bus.publish(key, payload)
    env.bus.dispatch(0.0)
    buffers = env.reply_actions.tolist(), env.reply_sizes.tolist()
    outcome = (dict(env.rejections.counts), set(env.replies), *buffers)
    env.replies.clear()
    return outcome


def test_forged_answers_are_taken_only_as_the_python_reader_takes_them():
    compiled, python, rng = env_in_a_tick(False), env_in_a_tick(True), np.random.default_rng(6)
    key = f"moomdp/{RUN}/action/miner-1"
    valid = encode("action", RUN, agent="miner-1", tick=1, actions=bytes([0, 3, 1]), entries=bytes(range(12)))
    others = [
        valid[:-1],
        valid + b"\0",
        valid.replace(b"miner-1", b"miner-2"),
        encode("action", RUN, agent="miner-1", tick=1, actions=bytes([0, 9, 1]), entries=bytes(12)),
        encode("action", RUN, agent="miner-1", tick=2, actions=bytes([0, 3, 1]), entries=bytes(12)),
        encode("action", RUN, agent="miner-1", tick=1, actions=bytes([0, 3]), entries=bytes(8)),
        encode("action", RUN, agent="miner-1", tick=1, actions=bytes([0, 3, 1]), entries=bytes(8)),
        encode("action", RUN, agent="miner-1", tick=1, actions=bytes([0, 3, 1]), entries=bytes(12), note=1),
    ]
    taken = 0
    for payload in [valid, *others, *(forgery(valid, rng) for _ in range(2000))]:
        got = answer_outcome(compiled, key, payload)
        assert got == answer_outcome(python, key, payload)
        taken += bool(got[1])
    assert 0 < taken < 2000 and compiled.rejections.total > 100  # both outcomes were tried
    assert answer_outcome(compiled, key, valid)[3][1][:3] == list(np.frombuffer(bytes(range(12)), "<u4"))


def test_the_env_server_reads_answers_and_steps_in_compiled_calls(monkeypatch):
    decoded, written = [], []
    decode, state_message = env_server.decode, Environments.state_message
    monkeypatch.setattr(env_server, "decode", lambda *a: decoded.append(a[1]) or decode(*a))
    monkeypatch.setattr(Environments, "state_message", lambda *a: written.append(1) or state_message(*a))
    orchestrator = run_loopback(RunConfig(trials=1, episodes=3, eval_every=50, seed=1))
    assert orchestrator.summary()["env_steps"] > 100
    assert "action" not in decoded
    assert len(written) == 3  # the first state of each episode; the others come with the step
