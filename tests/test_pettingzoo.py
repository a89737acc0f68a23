"""Every domain as a PettingZoo environment: PettingZoo's own checkers, and the same
trajectory as the runtime's env server for the same seed and actions."""

import random
import subprocess
import sys
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from moomdp.core.config import RunConfig
from moomdp.core.domain import DOES_NOT_ACT
from moomdp.core.protocol import RUNNING, TERMINAL
from moomdp.learners.agent import LearningAgent
from moomdp.pettingzoo import env, parallel_env
from moomdp.runtime.episode import Environments

CASES = [
    ("goldmine", {}),
    ("goldmine", {"observation": "kappa", "preset": "bracis2016"}),
    ("climbing", {}),
    ("pursuit", {"observation": "kappa", "preys": 2}),
    ("predator-prey", {"observation": "kappa", "preset": "tcyb2018"}),
]


@pytest.mark.parametrize(("domain", "kwargs"), CASES)
def test_pettingzoos_own_checkers_pass(domain, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice only: agent names with '_', all-zero observations
        parallel_api_test(parallel_env(domain, **kwargs), num_cycles=1000)
        parallel_seed_test(lambda: parallel_env(domain, **kwargs))
        api_test(env(domain, **kwargs), num_cycles=200)


@pytest.mark.parametrize("domain", ["goldmine", "pursuit", "predator-prey"])
def test_the_same_seed_and_actions_give_the_env_servers_trajectory(domain):
    """Trial 3 of a run with seed 9, two episodes: every state, reward and end."""
    config = RunConfig(domain=domain, seed=9, trials=4)
    servers = Environments(config.domain_model, config.gamma, config.seed, 0, 4, 4)
    servers.new_trial(3)
    zoo = parallel_env(domain)
    rng = random.Random(0)
    for episode in range(2):
        obs, _ = zoo.reset(seed=9, options={"trial": 3}) if episode == 0 else zoo.reset()
        servers.start(3, episode, False, 0)
        for _ in range(60):
            assert (zoo.state() == _objects(servers, 3)).all()
            actions = {a: zoo.action_space(a).sample() for a in zoo.agents}
            if rng.random() < 0.3:
                actions.pop(zoo.agents[0])  # an agent that does not act
            joint = np.array([[actions.get(a, DOES_NOT_ACT) for a in zoo.possible_agents]], np.int64)
            _, rewards, ends, caps, _ = zoo.step(actions)
            servers.act(np.array([3]), joint)
            assert set(rewards.values()) == {servers.reward[3]}
            assert all(ends.values()) == (servers.done[3] != RUNNING)
            if not zoo.agents:
                break
        servers.done[3] = TERMINAL  # an episode cut short here: both start the next one


def _objects(servers, slot):
    return np.concatenate([a[slot].astype(np.int64) for a in servers.objects.values()])


@pytest.mark.parametrize(
    ("domain", "params"),
    [("goldmine", {}), ("predator-prey", {"preset": "clean"}), ("predator-prey", {"preset": "tcyb2018"})],
)
def test_the_kappa_observation_is_the_key_a_dooq_agent_learns_over(domain, params):
    zoo = parallel_env(domain, observation="kappa", **params)
    config = RunConfig(domain=domain, domain_args=params)
    agents = {a: LearningAgent(config, a) for a in config.agent_ids}
    obs, _ = zoo.reset(seed=1)
    for _ in range(60):
        codes = zoo.codec.code(zoo._state)
        for agent, seen in obs.items():
            assert tuple(seen.tolist()) == agents[agent].key(codes)
            assert zoo.observation_space(agent).contains(seen)
        obs, *_ = zoo.step({a: zoo.action_space(a).sample() for a in zoo.agents})
        if not zoo.agents:
            break


def test_without_pettingzoo_the_error_says_what_to_install():
    code = "import sys; sys.modules['pettingzoo'] = None; import moomdp.pettingzoo"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert "moomdp.pettingzoo needs PettingZoo and Gymnasium: pip install 'moomdp[pettingzoo]'" in done.stderr
