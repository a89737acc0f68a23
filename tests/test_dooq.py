"""Eq. 1 and Eq. 2 on a hand-computed sequence, and coordination in the climbing game."""

import random

import pytest
from learners import observe, rows, stream

from moomdp.core.config import RunConfig
from moomdp.core.protocol import RUNNING, TERMINAL, TRUNCATED
from moomdp.learners import dooq
from moomdp.learners.agent import LearningAgent

S1, S2, S3 = 0, 1, 2
GAMMA = 0.9


def test_eq1_eq2_hand_computed_sequence():
    q, best, policy = rows(3, 5)
    entries = 0

    def update(row, action, reward, following):
        nonlocal entries
        target = reward if following is None else reward + GAMMA * best[following]
        entries += dooq.update(q, best, policy, row, action, target)

    update(S1, 2, 0.0, S2)  # 0 + 0.9 * 0 = 0: stored, max not raised
    assert q[S1].tolist() == [-1, -1, 0.0, -1, -1] and policy[S1] == -1
    update(S2, 4, 100.0, None)  # terminal: target = r
    assert q[S2, 4] == 100.0 and policy[S2] == 4
    update(S1, 2, 0.0, S2)  # 0 + 0.9 * 100 = 90 raises max Q(s1) -> pi(s1) = 2
    assert q[S1, 2] == 90.0 and policy[S1] == 2
    update(S1, 3, 50.0, None)  # 50 < 90: stored, pi unchanged
    assert q[S1, 3] == 50.0 and policy[S1] == 2
    update(S1, 3, 0.0, S2)  # 90 ties the max: not raised, pi unchanged
    assert q[S1, 3] == 90.0 and policy[S1] == 2
    update(S1, 1, 100.0, S2)  # 100 + 90 = 190 raises the max -> pi(s1) = 1
    assert q[S1, 1] == 190.0 and policy[S1] == 1
    update(S1, 1, 0.0, None)  # optimistic: a lower target never lowers Q
    assert q[S1, 1] == 190.0
    assert best.tolist() == [190.0, 100.0, 0.0] and entries == 4


def test_the_agent_bootstraps_from_the_state_it_reaches_unless_the_episode_ended_there():
    """Through the agent's compiled path: an s' never seen counts 0, a seen one its max,
    a terminal one nothing, and a truncated one its max (the episode was cut, not over)."""
    config = RunConfig()
    codec = config.domain_model.codec()
    agent = LearningAgent(config, "miner-0")
    states = [codec.code({"miner": [(0, c), (1, 1), (2, 2)], "gold": [(4, 4)] * 6}) for c in range(3)]
    q = {}  # Eq. 1 by hand: (state, action) -> value
    last = None  # the (state, action) the next entry's reward pays

    def step(episode, k, reward, done, state):
        nonlocal last
        action = observe(agent, episode, k, False, reward, done, states[state])
        if k > 0:
            seen = [v for (s, _), v in q.items() if s == state and done != TERMINAL]
            q[last] = max(q.get(last, 0.0), reward + config.gamma * max(seen) if seen else reward)
        last = (state, action)
        return last

    step(0, 0, 0.0, RUNNING, 0)
    step(0, 1, 10.0, RUNNING, 1)  # state 1 never seen: 10
    cut = step(0, 2, 0.0, RUNNING, 2)
    step(0, 3, 1.0, TRUNCATED, 0)  # cut short in state 0, seen: 1 + 0.9 * 10
    over = step(1, 0, 0.0, RUNNING, 1)
    step(1, 1, 5.0, TERMINAL, 0)  # over in state 0: 5
    for (state, action), value in q.items():
        assert agent.value(0, agent.key(states[state]), action) == value, (state, action)
    assert (q[cut], q[over]) == (1.0 + 0.9 * 10.0, 5.0)


def test_greedy_uses_the_policy_else_the_seeded_tie_break():
    q, best, policy = rows(2, 5)
    dooq.update(q, best, policy, S1, 3, 1.0)
    mt, pos = stream(7)
    greedy = [dooq.act(policy, S1, False, 1.0, 5, mt, pos, 0) for _ in range(50)]
    unset = [dooq.act(policy, S2, False, 1.0, 5, mt, pos, 0) for _ in range(100)]
    never = [dooq.act(policy, -1, False, 1.0, 5, mt, pos, 0) for _ in range(100)]
    draws = random.Random(7)  # the policy draws nothing; an unset one draws randrange(5)
    assert greedy == [3] * 50 and unset + never == [draws.randrange(5) for _ in range(200)]


def test_exploration_rate():
    q, best, policy = rows(1, 5)
    dooq.update(q, best, policy, S1, 0, 1.0)
    mt, pos = stream(1)
    actions = [dooq.act(policy, S1, True, 0.1, 5, mt, pos, 0) for _ in range(10_000)]
    off_policy = sum(a != 0 for a in actions) / len(actions)
    assert off_policy == pytest.approx(0.1 * 4 / 5, abs=0.01)


def test_snapshot_restore_resumes_exactly():
    config = RunConfig(trials=2)
    codec = config.domain_model.codec()
    domain = config.domain_model.mdp
    a = LearningAgent(config, "miner-0")
    rng = random.Random(3)
    for step in range(300):
        state = codec.code(domain.base_state(rng))
        done = TERMINAL if step == 299 else RUNNING
        observe(a, 0, step, False, float(step % 7 == 0), done, state, trial=1)
    snap = a.snapshot(1)
    b = LearningAgent(config, "miner-0")
    b.restore(1, snap)
    assert b.snapshot(1) == snap and snap["table"]["entries"] > 100
    states = [codec.code(domain.base_state(rng)) for _ in range(100)]
    runs = [
        [observe(x, 1, k, False, float(k % 5 == 0), RUNNING, s, trial=1) for k, s in enumerate(states)]
        for x in (a, b)
    ]
    assert runs[0] == runs[1] and len(set(runs[0])) > 1
    assert a.snapshot(1) == b.snapshot(1) and a.snapshot(1) != snap


# The climbing game (Claus & Boutilier 1998), shifted by +30 so rewards are >= 0.
CLIMBING = [[11, -30, 0], [-30, 7, 6], [0, 0, 5]]
PAYOFF = [[r + 30 for r in row] for row in CLIMBING]


class IndependentQ:
    """Naive independent Q-learning with a learning rate: the baseline that fails."""

    def __init__(self, seed, alpha=0.1, epsilon=0.1):
        self.q, self.rng, self.alpha, self.epsilon = [0.0] * 3, random.Random(seed), alpha, epsilon

    def act(self, explore):
        if explore and self.rng.random() < self.epsilon:
            return self.rng.randrange(3)
        best = max(self.q)
        return self.rng.choice([a for a in range(3) if self.q[a] == best])

    def update(self, action, reward):
        self.q[action] += self.alpha * (reward - self.q[action])


class OneStateDOOQ:
    """DOO-Q's rules on the game's single state."""

    def __init__(self, seed, epsilon=0.1):
        (self.q, self.best, self.policy), (self.mt, self.pos) = rows(1, 3), stream(seed)
        self.epsilon = epsilon

    def act(self, explore):
        return dooq.act(self.policy, 0, explore, self.epsilon, 3, self.mt, self.pos, 0)

    def update(self, action, reward):
        dooq.update(self.q, self.best, self.policy, 0, action, reward)


def greedy_joint_after_training(make, seed, episodes=10_000):
    # (a, a) needs both agents to explore at once, about once in 900 episodes
    agents = [make(seed * 10 + i) for i in range(2)]
    for _ in range(episodes):  # one-step episodes of a stateless game
        a, b = (agent.act(explore=True) for agent in agents)
        for agent, own in zip(agents, (a, b)):
            agent.update(own, float(PAYOFF[a][b]))
    return tuple(agent.act(explore=False) for agent in agents)


def test_dooq_coordinates_on_the_climbing_game_where_independent_learners_fail():
    seeds = range(20)
    coordinated = [greedy_joint_after_training(OneStateDOOQ, s) for s in seeds]
    naive = [greedy_joint_after_training(IndependentQ, s) for s in seeds]
    assert all(joint == (0, 0) for joint in coordinated)  # the optimum, 41, every time
    assert sum(joint == (0, 0) for joint in naive) <= 5  # mostly miscoordinated
