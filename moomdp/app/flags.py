"""A run configuration as command-line flags, both ways: what ``moomdp run`` and the
orchestrator take, and what a command that starts other processes passes them."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from moomdp.core.algorithms import ALGORITHMS, SHARE_NODES
from moomdp.core.config import ConfigError, RunConfig


def boolean(text: str) -> bool:
    """A true-or-false flag's value: true or false (any case), 1 or 0."""
    value = {"true": True, "1": True, "false": False, "0": False}.get(text.lower())
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not true or false")
    return value


EXPERIMENT_FLAGS = {
    # flag: (RunConfig field, type, help)
    "--run-id": ("run_id", str, "names the run's keys moomdp/<run-id>/**"),
    "--algorithm": (
        "algorithm",
        str,
        f"learner: {', '.join(ALGORITHMS)}; or several of {','.join(SHARE_NODES)} on the same trials "
        "in one run",
    ),
    "--trials": ("trials", int, "independent trials"),
    "--episodes": ("episodes", int, "learning episodes per trial"),
    "--eval-every": ("eval_every", int, "an evaluation after every N learning episodes"),
    "--eval-episodes": ("eval_episodes", int, "greedy episodes per evaluation (results.csv: their means)"),
    "--eval-starts": (
        "eval_starts",
        int,
        "evaluation episodes from N fixed starts, the same in every trial (0: drawn as learning ones)",
    ),
    "--eval-at-start": ("eval_at_start", boolean, "true: evaluate before the first learning episode too"),
    "--eval-early": (
        "eval_early",
        boolean,
        "true: evaluate before the last learning episode of each eval-every (as the original Goldmine SAQL)",
    ),
    "--eval-cap": ("eval_cap", int, "step cap of an evaluation episode"),
    "--learn-cap": ("learn_cap", int, "step cap of a learning episode (0: none)"),
    "--seed": ("seed", int, "run seed"),
    "--alpha": ("alpha", float, "learning rate of the Q-learning baselines (iql, maql, saql)"),
    "--first-trial": ("first_trial", int, "number of the first trial"),
    "--domain": ("domain", str, "the registered domain (moomdp domains lists them)"),
    "--parallel-trials": ("parallel_trials", int, "trials stepped together (0: all); results do not change"),
    "--checkpoint-every": (
        "checkpoint_every",
        int,
        "checkpoint every N episodes, to survive a crash",
    ),
    "--time-limit": ("time_limit", float, "seconds per trial before it stops early (0: none)"),
}
DOMAIN_ALIASES = {
    # flag: (Goldmine's parameter, type, help)
    "--preset": ("preset", str, "Goldmine's map: paper or bracis2016"),
    "--grid": ("grid", int, "Goldmine's grid side"),
    "--miners": ("miners", int, "Goldmine's miners, one agent node each"),
    "--gold": ("gold", int, "Goldmine's gold pieces"),
}
"""Short flags for Goldmine's parameters: ``--grid 7`` is ``--domain-arg grid=7``."""


def parse_domain_args(items: list[str]) -> dict[str, str]:
    """``--domain-arg KEY=VALUE`` flags as a map.

    Raises:
        ConfigError: one is not KEY=VALUE.
    """
    domain_args = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ConfigError(f"--domain-arg {item!r} is not KEY=VALUE")
        domain_args[key] = value
    return domain_args


def read_domain_args(path: Path | None) -> dict:
    """``--domain-args FILE``: a JSON object of the domain's parameters ({} without one).

    Raises:
        ConfigError: the file cannot be read, or is not a JSON object.
    """
    if path is None:
        return {}
    try:
        values = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--domain-args {path}: {exc}") from None
    if not isinstance(values, dict):
        raise ConfigError(f"--domain-args {path}: not a JSON object of parameter names and values")
    return values


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The run configuration that the flags give.

    Raises:
        ConfigError: a flag's value, or the configuration, cannot run.
    """
    domain_args = {**read_domain_args(args.domain_args), **parse_domain_args(args.domain_arg)}
    for flag, (name, *_) in DOMAIN_ALIASES.items():
        value = getattr(args, f"alias_{name}")
        if value is not None:
            if args.domain != "goldmine":
                raise ConfigError(f"{flag} is Goldmine's; for domain {args.domain} use --domain-arg")
            domain_args[name] = value
    fields = {name: getattr(args, name) for name, *_ in EXPERIMENT_FLAGS.values()}
    chosen = [a for a in (args.algorithm, *getattr(args, "learner", ())) if a]
    fields["algorithm"] = ",".join(chosen) or RunConfig.algorithm
    return RunConfig(**fields, domain_args=domain_args)


def config_flags(config: RunConfig) -> list[str]:
    """The command-line flags that give ``config`` (the inverse of config_from_args)."""
    flags = [a for flag, (name, *_) in EXPERIMENT_FLAGS.items() for a in (flag, str(getattr(config, name)))]
    return flags + [a for k, v in config.domain_args.items() for a in ("--domain-arg", f"{k}={v}")]
