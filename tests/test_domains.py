"""The domain interface: the registry, the conformance checker, the built-in domains
through the runtime, and a domain from a separately installed package."""

import copy
import json
import os
import random
import signal
import textwrap

import pytest
from conftest import loopback_results, moomdp, one_line_error, spawn, wait_into_run

from moomdp import domains
from moomdp.app.launch import run_loopback
from moomdp.core.config import ConfigError, RunConfig
from moomdp.domains.climbing import ClimbingGame
from moomdp.domains.goldmine import GoldmineDomain
from moomdp.domains.pursuit import CAUGHT, Pursuit, PursuitParams
from moomdp.testing import DomainCheckError, check_domain


def test_the_registry_lists_and_builds_the_builtin_domains():
    assert {"goldmine", "climbing", "pursuit"} <= set(domains.names())
    assert domains.get("goldmine") is GoldmineDomain
    assert domains.params("pursuit", {"grid": "7", "leap_prob": "1"}) == PursuitParams(grid=7, leap_prob=1.0)
    with pytest.raises(domains.DomainError, match="unknown domain 'nope' \\(registered: climbing, "):
        domains.get("nope")
    with pytest.raises(domains.DomainError, match="domain pursuit has no parameter 'size'"):
        domains.params("pursuit", {"size": 3})
    with pytest.raises(domains.DomainError, match="grid must be int, not 'x'"):
        domains.params("pursuit", {"grid": "x"})
    with pytest.raises(domains.DomainError, match="grid must be int, not True"):
        domains.params("pursuit", {"grid": True})


def test_the_configuration_records_every_domain_parameter():
    config = RunConfig(domain="pursuit", algorithm="saql", domain_args={"grid": 6})
    assert config.domain_args == {"grid": 6, "preys": 1, "leap_prob": 0.8}
    assert RunConfig.from_dict(config.to_dict()) == config
    assert config.agent_ids == ("saql",)
    assert RunConfig(domain="pursuit").agent_ids == ("hunter-0", "leaper-0")
    with pytest.raises(ConfigError, match="domain climbing does not support saql"):
        RunConfig(domain="climbing", algorithm="saql")
    with pytest.raises(ConfigError, match="maql needs every agent to have the same number of actions"):
        RunConfig(domain="pursuit", algorithm="maql")
    with pytest.raises(ConfigError, match="configuration field domain_args has the wrong type"):
        RunConfig.from_dict({**config.to_dict(), "domain_args": [1]})


@pytest.mark.parametrize(
    ("name", "args"),
    [("goldmine", {}), ("goldmine", {"preset": "bracis2016", "miners": 4, "grid": 6}), ("climbing", {}),
     ("pursuit", {}), ("pursuit", {"preys": 3, "grid": 4})],
)  # fmt: skip
def test_the_builtin_domains_pass_the_checker(name, args):
    assert check_domain(domains.make(name, args, 0.9), 1500) == 1500


class _Broken(Pursuit):
    """Pursuit with one fault, chosen by ``fault``."""

    def __init__(self, fault):
        super().__init__()
        self.fault = fault

    def step(self, state, joint, rng):
        reward = super().step(state, joint, rng)
        if self.fault == "reward":
            return -1.0
        if self.fault == "luck":
            state["hunter"][0][0] = random.randrange(self.params.grid)  # not the trial's generator
        return reward

    def episode_start(self, base, rng):
        if self.fault == "alias":
            return {**copy.deepcopy(base), "prey": base["prey"]}
        return super().episode_start(base, rng)


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("reward", "pursuit: reward -1.0 is not finite and >= 0, from state {'hunter'"),
        ("luck", "pursuit: step is not determined by its generator, from state"),
        ("alias", "pursuit: episode_start's state shares object lists with the base state"),
    ],
)
def test_the_checker_names_the_fault_and_the_state(fault, message):
    with pytest.raises(DomainCheckError, match=message.replace("(", "\\(")):
        check_domain(_Broken(fault), 500)


def test_the_checker_catches_a_compiled_transition_that_differs_from_the_rules():
    goldmine = GoldmineDomain()
    real = goldmine.coded

    def off_by_one(codec):
        coded = real(codec)
        *moves, rewards = coded.tables
        coded.tables = (*moves, rewards * 1.01)  # Eq. 10's rewards, slightly off
        return coded

    goldmine.coded = off_by_one
    with pytest.raises(DomainCheckError, match=r"goldmine: the compiled transition differs from step\(\)"):
        check_domain(goldmine, 3000)


def test_the_python_path_gives_the_compiled_paths_results(monkeypatch):
    """Goldmine run through its rules, one decoded state at a time, as a domain
    without a compiled transition is: the same results.csv."""
    config = RunConfig(trials=2, episodes=30, eval_every=10, seed=5)
    compiled = run_loopback(config).rows
    monkeypatch.setattr(GoldmineDomain, "coded", lambda self, codec: None)
    assert run_loopback(config).rows == compiled


def test_pursuit_moves_the_prey_by_nature_and_leaps_by_chance():
    domain = Pursuit()
    state = {"hunter": [[0, 0]], "leaper": [[4, 4]], "prey": [[2, 2]]}
    prey_cells, leaps = set(), 0
    rng = random.Random(1)
    for _ in range(200):
        s = copy.deepcopy(state)
        domain.step(s, [4, 0], rng)  # the hunter stays, the leaper leaps north (clamped: stays)
        prey_cells.add(tuple(s["prey"][0]))
        s = {"hunter": [[0, 0]], "leaper": [[2, 0]], "prey": [[4, 4]]}
        domain.step(s, [4, 0], rng)
        leaps += s["leaper"][0] == [2, 2]
    assert prey_cells == {(2, 2), (1, 2), (3, 2), (2, 1), (2, 3)}
    assert 140 < leaps < 180  # leap_prob 0.8 of 200
    caught = {"hunter": [[1, 2]], "leaper": [[2, 3]], "prey": [[2, 2]]}
    assert domain.step(caught, [4, 8], rng) == 10.0 and caught["prey"] == [CAUGHT]
    assert domain.terminal(caught)


def test_dooq_finds_the_climbing_games_optimum_where_independent_learners_do_not():
    """Claus & Boutilier's climbing game: 41 (11 + 30) is the optimum. Independent
    Q-learners settle on a safer joint action; DOO-Q's optimistic max update and
    policy cache find the optimum in every trial."""
    game = ClimbingGame()
    assert game.payoff(0, 0) == 41 and game.payoff(0, 1) == 0 and game.payoff(2, 2) == 35
    base = dict(domain="climbing", trials=10, episodes=5000, eval_every=5000, seed=2)
    dooq = run_loopback(RunConfig(**base, algorithm="dooq")).rows
    iql = run_loopback(RunConfig(**base, algorithm="iql")).rows
    assert [r.ret for r in dooq] == [41.0] * 10
    assert all(r.ret < 41.0 for r in iql) and len(iql) == 10


@pytest.mark.parametrize(
    "args",
    [
        ["--domain", "climbing", "--algorithm", "dooq,iql,maql", "--trials", "3", "--episodes", "200"],
        ["--domain", "pursuit", "--algorithm", "dooq", "--trials", "2", "--episodes", "30",
         "--learn-cap", "60"],
        ["--domain", "pursuit", "--algorithm", "saql", "--trials", "2", "--episodes", "30",
         "--learn-cap", "60", "--domain-arg", "preys=2"],
    ],
)  # fmt: skip
def test_other_domains_run_as_processes_as_in_loopback(tmp_path_factory, tmp_path, args):
    args = [*args, "--eval-every", "10", "--eval-cap", "60", "--seed", "4"]
    expected = loopback_results(tmp_path_factory, args)
    done = moomdp("run", *args, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "results.csv").read_text() == expected
    assert len(expected.splitlines()) > 5


PURSUIT = ["--domain", "pursuit", "--trials", "2", "--episodes", "300", "--eval-every", "50",
           "--learn-cap", "100", "--eval-cap", "100", "--seed", "4", "--checkpoint-every", "10"]  # fmt: skip


def test_a_killed_env_server_of_another_domain_resumes_with_nature_where_it_was(
    router, tmp_path_factory, tmp_path
):
    """The env server holds the generator that moves the prey: killed and resumed, it
    rolls back to the checkpoint with it, and the results do not change."""
    expected = loopback_results(tmp_path_factory, PURSUIT)
    common = ["--run-id", "pursuit-kill", "--connect", router, "--timeout", "30"]
    state = ["--state-dir", str(tmp_path / "state")]
    cmds = {
        "orchestrator": ["-v", "orchestrator", *common, *PURSUIT, "--out", str(tmp_path / "out")],
        "env-server": ["env-server", *common, *state],
        **{a: ["agent", "--agent", a, *common, *state] for a in ("hunter-0", "leaper-0")},
    }
    procs = {name: spawn(*cmd) for name, cmd in cmds.items()}
    wait_into_run(procs["orchestrator"], 3)
    assert procs["env-server"].poll() is None, "the run ended before the kill"
    os.kill(procs["env-server"].pid, signal.SIGKILL)
    procs["env-server"].wait()
    procs["env-server"] = spawn(*cmds["env-server"], "--resume")
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, (name, err)
    assert (tmp_path / "out" / "results.csv").read_text() == expected


PLUGIN = '''
    import random
    from dataclasses import dataclass

    from moomdp.core.domain import Agent, Domain
    from moomdp.core.formalism import Attribute, ObjectClass


    @dataclass(frozen=True)
    class CoinParams:
        """A coin game's parameter."""

        sides: int = 2
        """Sides of the coin."""


    class Coin(Domain):
        """Both players win when they call the same side."""

        name = "coin"
        Params = CoinParams
        algorithms = ("dooq", "iql")

        def __init__(self, params=CoinParams(), gamma=0.9):
            super().__init__(params, gamma)
            self.classes = (ObjectClass("caller", (Attribute("called", (0, 1)),)),)
            self.counts = {"caller": 2}
            names = tuple(f"side{i}" for i in range(params.sides))
            self.agents = tuple(Agent(f"caller-{i}", "caller", i, names) for i in range(2))
            self.abstracted = frozenset()

        def base_state(self, rng):
            return {"caller": [[0], [0]]}

        def episode_start(self, base, rng):
            return {"caller": [[0], [0]]}

        def step(self, state, joint, rng):
            state["caller"] = [[1], [1]]
            return float(joint[0] == joint[1])

        def terminal(self, state):
            return state["caller"][0] == [1]
'''


def test_a_domain_from_an_installed_package_is_found_through_its_entry_point(tmp_path):
    site = tmp_path / "site"
    (site / "coin_game").mkdir(parents=True)
    (site / "coin_game" / "__init__.py").write_text(textwrap.dedent(PLUGIN))
    info = site / "coin_game-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: coin-game\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[moomdp.domains]\ncoin = coin_game:Coin\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    listed = moomdp("domains", env=env)
    assert "coin: Both players win when they call the same side." in listed.stdout, listed.stderr
    assert "--domain-arg sides=2  Sides of the coin." in listed.stdout
    assert moomdp("check-domain", "coin", "--transitions", "200", env=env).returncode == 0
    args = ["--domain", "coin", "--trials", "2", "--episodes", "50", "--eval-every", "25", "--seed", "1"]
    loop = moomdp("run", "--loopback", *args, "--out", str(tmp_path / "a"), env=env)
    dist = moomdp("run", *args, "--out", str(tmp_path / "b"), env=env)
    assert loop.returncode == 0 and dist.returncode == 0, loop.stderr + dist.stderr
    assert (tmp_path / "a" / "results.csv").read_text() == (tmp_path / "b" / "results.csv").read_text()
    assert json.loads((tmp_path / "b" / "config.json").read_text())["domain_args"] == {"sides": 2}
    bad = moomdp("run", "--loopback", "--domain", "coin", "--domain-arg", "sides=x", env=env)
    assert one_line_error(bad, bad.stderr) == "moomdp run: error: domain coin: sides must be int, not 'x'"
