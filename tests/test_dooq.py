"""Eq. 1 and Eq. 2 on a hand-computed sequence, and coordination in the climbing game."""

import random

import pytest

from moomdp.dooq import DOOQ
from moomdp.seeding import below


def test_eq1_eq2_hand_computed_sequence():
    q = DOOQ(5, random.Random(0), gamma=0.9, epsilon=0.1)
    q.update("s1", 2, 0.0, "s2")  # 0 + 0.9 * 0 = 0: stored, max not raised
    assert q.values() == {("s1", 2): 0.0} and "s1" not in q.policy
    q.update("s2", 4, 100.0, None)  # terminal: target = r
    assert q.values()[("s2", 4)] == 100.0 and q.policy["s2"] == 4
    q.update("s1", 2, 0.0, "s2")  # 0 + 0.9 * 100 = 90 raises max Q(s1) -> pi(s1) = 2
    assert q.values()[("s1", 2)] == 90.0 and q.policy["s1"] == 2
    q.update("s1", 3, 50.0, None)  # 50 < 90: stored, pi unchanged
    assert q.values()[("s1", 3)] == 50.0 and q.policy["s1"] == 2
    q.update("s1", 3, 0.0, "s2")  # 90 ties the max: not raised, pi unchanged
    assert q.values()[("s1", 3)] == 90.0 and q.policy["s1"] == 2
    q.update("s1", 1, 100.0, "s2")  # 100 + 90 = 190 raises the max -> pi(s1) = 1
    assert q.values()[("s1", 1)] == 190.0 and q.policy["s1"] == 1
    q.update("s1", 1, 0.0, None)  # optimistic: a lower target never lowers Q
    assert q.values()[("s1", 1)] == 190.0
    assert (q.max_value("s1"), q.max_value("s2"), q.max_value("s3")) == (190.0, 100.0, 0.0)
    assert q.entries == 4


def test_greedy_uses_the_policy_else_a_seeded_tie_break():
    q = DOOQ(5, random.Random(7), epsilon=1.0)
    q.update("s", 3, 1.0, None)
    assert {q.act("s", explore=False) for _ in range(50)} == {3}
    unseen = [q.act("t", explore=False) for _ in range(200)]
    assert set(unseen) == {0, 1, 2, 3, 4}
    same = DOOQ(5, random.Random(7), epsilon=1.0)
    same.update("s", 3, 1.0, None)
    assert [same.act("s", explore=False) for _ in range(50)] + [
        same.act("t", explore=False) for _ in range(200)
    ] == [3] * 50 + unseen


def test_exploration_rate():
    q = DOOQ(5, random.Random(1), epsilon=0.1)
    q.update("s", 0, 1.0, None)
    actions = [q.act("s", explore=True) for _ in range(10_000)]
    off_policy = sum(a != 0 for a in actions) / len(actions)
    assert off_policy == pytest.approx(0.1 * 4 / 5, abs=0.01)


def test_snapshot_restore_resumes_exactly():
    a = DOOQ(5, random.Random(3))
    a.update("s", 1, 5.0, None)
    snap = a.snapshot()
    b = DOOQ(5, random.Random(99))
    b.restore(snap)
    assert [a.act("x", True) for _ in range(20)] == [b.act("x", True) for _ in range(20)]
    assert b.values() == a.values() and b.policy == a.policy and b.entries == a.entries == 1


# The climbing game (Claus & Boutilier 1998), shifted by +30 so rewards are >= 0.
CLIMBING = [[11, -30, 0], [-30, 7, 6], [0, 0, 5]]
PAYOFF = [[r + 30 for r in row] for row in CLIMBING]


class IndependentQ:
    """Naive independent Q-learning with a learning rate: the baseline that fails."""

    def __init__(self, rng, alpha=0.1, epsilon=0.1):
        self.q, self.rng, self.alpha, self.epsilon = [0.0] * 3, rng, alpha, epsilon

    def act(self, key, explore):
        if explore and self.rng.random() < self.epsilon:
            return self.rng.randrange(3)
        best = max(self.q)
        return self.rng.choice([a for a in range(3) if self.q[a] == best])

    def update(self, key, action, reward, next_key):
        self.q[action] += self.alpha * (reward - self.q[action])


def greedy_joint_after_training(make, seed, episodes=10_000):
    # (a, a) needs both agents to explore at once, about once in 900 episodes
    agents = [make(random.Random(seed * 10 + i)) for i in range(2)]
    for _ in range(episodes):  # one-step episodes of a stateless game
        a, b = (agent.act("s", explore=True) for agent in agents)
        for agent, own in zip(agents, (a, b)):
            agent.update("s", own, float(PAYOFF[a][b]), None)
    return tuple(agent.act("s", explore=False) for agent in agents)


def test_dooq_coordinates_on_the_climbing_game_where_independent_learners_fail():
    seeds = range(20)
    dooq = [greedy_joint_after_training(lambda r: DOOQ(3, r, epsilon=0.1), s) for s in seeds]
    naive = [greedy_joint_after_training(IndependentQ, s) for s in seeds]
    assert all(joint == (0, 0) for joint in dooq)  # the optimum, 41, every time
    assert sum(joint == (0, 0) for joint in naive) <= 5  # mostly miscoordinated


def test_below_draws_what_randrange_draws():
    # below() replaces randrange on the hot path; the same stream must give the same numbers
    for n in (1, 2, 3, 5, 6, 15, 125, 216):
        a, b = random.Random(n), random.Random(n)
        assert [below(a, n) for _ in range(500)] == [b.randrange(n) for _ in range(500)]
        assert a.getstate() == b.getstate()
