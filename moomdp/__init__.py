"""MOO-MDP and DOO-Q: object-oriented multiagent reinforcement learning over Zenoh."""

__version__ = "0.1.0"
