"""A learner of one's own (moomdp.learners.learner) as agent nodes: what it is given, what the
runtime holds it to, and the example learner run distributed, through a killed and
resumed agent, with the results of loopback."""

from pathlib import Path

import numpy as np
import pytest
from conftest import moomdp, one_line_error, run_killing_an_agent

from examples import hysteretic
from examples.hysteretic import ALPHA, BETA, HystereticQ
from moomdp import run
from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.seeding import numpy_generator
from moomdp.learners.agent import TrialAgent
from moomdp.learners.learner import RUNNING, TERMINAL, Learner, LearnerError, Observation, Setting, load
from moomdp.runtime.agent_node import AgentNode
from moomdp.runtime.bus import LoopbackBus
from moomdp.runtime.component import RunError, serve
from moomdp.runtime.env_server import EnvServer
from moomdp.runtime.orchestrator import Orchestrator

HYSTERETIC = "examples.hysteretic:HystereticQ"


class Recorder(Learner):
    """Random moves from its generator; every observation kept, by (agent, trial)."""

    seen: dict[tuple[str, int], list[Observation]] = {}
    moves: dict[tuple[str, int], list[int]] = {}

    def __init__(self, setting: Setting) -> None:
        super().__init__(setting)
        self.seen = Recorder.seen.setdefault((setting.agent_id, setting.trial), [])
        self.moves = Recorder.moves.setdefault((setting.agent_id, setting.trial), [])

    def observe(self, obs: Observation) -> int:
        self.seen.append(obs)
        self.moves.append(int(self.setting.rng.integers(self.setting.n_actions)))
        return self.moves[-1]


class OutOfRange(Recorder):
    def observe(self, obs: Observation) -> int:
        return self.setting.n_actions


class Crashes(Recorder):
    def observe(self, obs: Observation) -> int:
        if obs.episode == 3:
            raise ZeroDivisionError("a bug in the learner")
        return 0


def config(algorithm, **kw):
    return RunConfig(**{"run_id": "own", "trials": 2, "episodes": 6, "eval_every": 3, "seed": 8,
                        "learn_cap": 200, "eval_cap": 100, **kw},
                     algorithm=algorithm)  # fmt: skip


def forget():
    Recorder.seen.clear()
    Recorder.moves.clear()


def test_a_learner_sees_each_episode_in_order_with_the_runs_steps_and_rewards():
    forget()
    rows = run(config("test_learner:Recorder"))
    cfg = config("test_learner:Recorder")
    assert sorted(Recorder.seen) == [(a, t) for a in cfg.agent_ids for t in (0, 1)]
    probe = TrialAgent(cfg, "miner-1")
    for (agent, _), seen in Recorder.seen.items():
        episodes = {}
        for obs in seen:
            episodes.setdefault(obs.episode, []).append(obs)
        assert sorted(episodes) == list(range(8))  # 6 learning episodes and 2 evaluations
        for number, steps in episodes.items():
            assert [o.step for o in steps] == list(range(len(steps)))
            assert steps[0].reward == 0 and [o.done for o in steps[:-1]] == [RUNNING] * (len(steps) - 1)
            assert steps[-1].done != RUNNING
            assert {o.evaluation for o in steps} == {number in (3, 7)}
        if agent == "miner-1":
            counts = cfg.domain_model.codec().counts
            for obs in seen[:50]:
                miners, gold = obs.objects[: counts["miner"]], obs.objects[counts["miner"] :]
                assert obs.kappa == probe.key({"miner": miners, "gold": gold})
    # an evaluation's steps and return as results.csv has them
    for row in rows:
        steps = [
            o for o in Recorder.seen[("miner-0", row.trial)] if o.episode == (3 if row.episode == 3 else 7)
        ]
        assert row.steps == len(steps) - 1
        assert row.ret == pytest.approx(sum(o.reward for o in steps))


def test_its_generator_comes_from_the_run_seed():
    forget()
    first = run(config("test_learner:Recorder"))
    moves = Recorder.moves[("miner-2", 1)]
    forget()
    assert run(config("test_learner:Recorder")) == first and Recorder.moves[("miner-2", 1)] == moves
    assert run(config("test_learner:Recorder", seed=9)) != first
    generator = numpy_generator(8, 1, "miner-2")
    assert moves[:100] == [int(generator.integers(5)) for _ in range(100)]


def test_the_hysteretic_update_raises_fast_and_lowers_slowly():
    setting = Setting("miner-0", 0, 5, 0.9, 0.0, RunConfig().domain_model, np.random.default_rng(0))
    learner = HystereticQ(setting)
    start, there = (1, 2), (3, 4)
    action = learner.observe(Observation(0, 0, False, 0.0, RUNNING, start, ()))
    learner.observe(Observation(0, 1, False, 10.0, RUNNING, there, ()))
    assert learner.q[start][action] == pytest.approx(ALPHA * 10.0)
    learner.q[there] = [0.0] * 5
    second = learner.last[1]
    learner.observe(Observation(0, 2, False, 0.0, TERMINAL, start, ()))
    assert learner.q[there][second] == 0.0  # delta 0: no change either way
    learner.q[there][second] = 4.0
    learner.last = (there, second)
    learner.observe(Observation(0, 3, False, 0.0, TERMINAL, start, ()))
    assert learner.q[there][second] == pytest.approx(4.0 - BETA * 4.0)
    assert learner.size() == 2 * 5


@pytest.mark.parametrize(
    "spec, why",
    [
        ("no_such_module:Learner", "learner no_such_module:Learner: cannot import no_such_module"),
        ("examples.hysteretic:ALPHA", "examples.hysteretic has no Learner subclass named ALPHA"),
    ],
)
def test_a_learner_that_cannot_be_loaded_is_one_line(spec, why):
    with pytest.raises(LearnerError, match=why):
        load(spec)
    done = moomdp("run", "--loopback", "--learner", spec, "--trials", "1", "--episodes", "2")
    assert done.returncode == 1 and why in one_line_error(done, done.stderr)


def test_a_name_that_is_no_learner_is_refused_by_the_configuration():
    with pytest.raises(ConfigError, match="or a learner of your own as MODULE:CLASS"):
        config("examples/hysteretic.py")
    assert config(f"dooq,{HYSTERETIC}").hosted_learners == (HYSTERETIC,)
    with pytest.raises(ConfigError, match="share a run"):
        config(f"saql,{HYSTERETIC}")


@pytest.mark.parametrize(
    "learner, why",
    [
        ("OutOfRange", r"returned 5 in trial 0 \(episode 0, step 0\); miner-0's actions are 0 to 4"),
        ("Crashes", r"raised in observe in trial 0: ZeroDivisionError\('a bug in the learner'\)"),
    ],
)
def test_a_learner_that_misbehaves_ends_the_run_saying_how(learner, why, caplog):
    with pytest.raises(RunError, match=why):
        run(config(f"test_learner:{learner}"), timeout=10)
    if learner == "Crashes":  # its traceback goes to the log, for its author
        assert any(r.exc_info and r.exc_info[0] is ZeroDivisionError for r in caplog.records)


def test_a_node_runs_only_the_learners_it_was_started_with():
    cfg = config("test_learner:Recorder")
    bus = LoopbackBus()
    components = [
        Orchestrator(bus, cfg, 10.0),
        EnvServer(bus, cfg.run_id, 10.0),
        *[AgentNode(bus, cfg.run_id, a, 10.0) for a in cfg.agent_ids],
    ]
    with pytest.raises(
        RunError, match="which miner-0 was not started with: start it with --learner test_learner"
    ):
        serve(bus, components)


RUN = ["--algorithm", "dooq", "--learner", "mylearners.hysteretic:HystereticQ", "--trials", "2",
       "--episodes", "40", "--eval-every", "20", "--learn-cap", "300", "--seed", "4",
       "--checkpoint-every", "5"]  # fmt: skip


def test_it_shares_a_run_with_a_built_in_learner_without_changing_its_results():
    mixed = run(config(f"dooq,{HYSTERETIC}"))
    assert {r.algorithm for r in mixed} == {"dooq", HYSTERETIC}
    assert [r for r in mixed if r.algorithm == "dooq"] == run(config("dooq"))


def test_a_package_of_ones_own_runs_distributed_through_a_killed_agent_as_in_loopback(tmp_path):
    """The example learner, copied into a package of the test's own, found from the
    working directory by the agent processes that ``moomdp run`` starts."""
    package = tmp_path / "mylearners"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "hysteretic.py").write_text(Path(hysteretic.__file__).read_text())
    done = moomdp("run", "--loopback", *RUN, "--out", "clean", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    clean = (tmp_path / "clean" / "results.csv").read_text()
    assert {line.split(",")[0] for line in clean.splitlines()[1:]} == {
        "dooq",
        "mylearners.hysteretic:HystereticQ",
    }
    run_killing_an_agent([*RUN, "--out", "killed"], "own-killed", "miner-1", cwd=tmp_path)
    assert (tmp_path / "killed" / "results.csv").read_text() == clean
