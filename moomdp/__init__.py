"""MOO-MDP and DOO-Q: object-oriented multiagent reinforcement learning over Zenoh.

The Python API::

    import moomdp

    config = moomdp.RunConfig(domain="climbing", algorithm="dooq", trials=5, episodes=2000)
    rows = moomdp.run(config)                       # every component in this process
    rows = moomdp.run(config, mode="processes")     # one OS process each, over Zenoh

``moomdp.domains`` is the registry (``get``, ``register``, ``names``),
:class:`Domain` the interface a new domain implements and :class:`Learner` the one a
learner of your own does.

The package's layers, each importing only those before it: ``core`` (the formalism,
the domain interface, the wire format, the configuration), ``domains``, ``learners``,
``runtime`` (the bus and the components), ``app`` (the command and its helpers);
``testing`` and ``pettingzoo`` serve domain authors and the MARL ecosystem.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from moomdp import domains
from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.domain import Agent, Domain
from moomdp.learners.learner import Learner, Observation, Setting

if TYPE_CHECKING:
    from moomdp.core.results import Row

__version__ = "0.1.0"
__all__ = [
    "Agent",
    "ConfigError",
    "Domain",
    "Learner",
    "Observation",
    "RunConfig",
    "Setting",
    "domains",
    "run",
]
MODES = ("loopback", "processes", "fused")


def run(
    config: RunConfig, mode: str = "loopback", out: str | Path | None = None, timeout: float = 60.0
) -> list[Row]:
    """Run ``config`` to the end and return its evaluation episodes (results.csv's rows).

    Args:
        mode: ``loopback``, every component in this process on the in-process bus; or
            ``processes``, each component in its own OS process over a Zenoh router on
            127.0.0.1, as ``moomdp run`` does; or ``fused``, no components, each
            episode in one compiled loop in this process (built-in learners on a domain
            with a compiled transition; :mod:`moomdp.runtime.fused`). All give the same
            rows.
        out: where the outputs go (results.csv, config.json, summary.json, the plot);
            None writes none in loopback, and uses a temporary directory for processes.
        timeout: seconds to wait for a peer before giving up.

    Raises:
        ConfigError: an unknown mode.
        RunError: the run failed (a component died or timed out); the message says which.
    """
    import tempfile

    from moomdp.app.launch import run_loopback, run_processes
    from moomdp.core.results import read_results

    if mode not in MODES:
        raise ConfigError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    if mode == "processes":
        with tempfile.TemporaryDirectory(prefix="moomdp-run-") as scratch:
            where = Path(out) if out is not None else Path(scratch)
            run_processes(config, where, timeout)
            return read_results(where / "results.csv")
    if mode == "fused":
        from moomdp.runtime.fused import FusedRun

        done: Any = FusedRun(config).run()
    else:
        done = run_loopback(config, timeout, out=None if out is None else Path(out))
    if out is not None:
        from moomdp.app.outputs import write_outputs

        write_outputs(Path(out), config, done.rows, done.summary())
    return sorted(done.rows)
