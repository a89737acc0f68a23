"""The ``moomdp`` command: a whole run, each component alone, a live view, plots."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from pathlib import Path

from moomdp.app.flags import DOMAIN_ALIASES, EXPERIMENT_FLAGS, config_from_args, parse_domain_args
from moomdp.core.algorithms import ALGORITHMS
from moomdp.core.config import RUN_ID, ConfigError, RunConfig

DEFAULT_OUT = "moomdp-out"
ROUTER_CLOSE_GRACE = 3.0
"""Seconds a stopping router waits for its Zenoh session to close before it exits."""


def _add_experiment(p: argparse.ArgumentParser, learner: bool = True) -> None:
    defaults = RunConfig()
    for flag, (name, typ, help_) in EXPERIMENT_FLAGS.items():
        p.add_argument(
            flag,
            dest=name,
            type=typ,
            default=getattr(defaults, name),
            help=f"{help_} (default: {getattr(defaults, name)})",
        )
    if learner:
        p.set_defaults(algorithm=None)  # with --learner alone, the run is the learner's alone
        _add_learner(p, "a learner of your own (moomdp.learners.learner) to run; with --algorithm, both run")
    p.add_argument(
        "--domain-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the domain, repeatable (moomdp domains lists them)",
    )
    p.add_argument(
        "--domain-args",
        type=Path,
        metavar="FILE",
        help="the domain's parameters as a JSON object; --domain-arg flags override it",
    )
    for flag, (name, typ, help_) in DOMAIN_ALIASES.items():
        p.add_argument(flag, dest=f"alias_{name}", type=typ, help=f"{help_}: --domain-arg {name}=VALUE")
    p.add_argument(
        "--out", type=Path, default=Path(DEFAULT_OUT), help="output directory (default: %(default)s)"
    )


def _add_learner(p: argparse.ArgumentParser, help_: str) -> None:
    p.add_argument("--learner", action="append", default=[], metavar="MODULE:CLASS", help=help_)


def _add_bus(p: argparse.ArgumentParser, run_id: bool = True) -> None:
    if run_id:
        p.add_argument("--run-id", default=RunConfig.run_id, help="the run to join (default: %(default)s)")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to (default: tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT", help="Zenoh endpoint to listen on"
    )
    p.add_argument("--zenoh-config", metavar="FILE", help="Zenoh JSON5 config (TLS, auth, a remote router)")
    _add_spin(p)


def _add_spin(p: argparse.ArgumentParser, default: str = "2; orchestrator and watch: 0") -> None:
    p.add_argument(
        "--spin-ms",
        type=float,
        metavar="MS",
        help="while messages flow, poll this long for the next one before sleeping: faster "
        f"lockstep steps for some CPU; 0 sleeps at once (default: {default})",
    )


def _add_timeout(p: argparse.ArgumentParser, default: float) -> None:
    p.add_argument(
        "--timeout",
        type=float,
        default=default,
        help="seconds to wait for a peer before giving up (default: %(default)s)",
    )


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="moomdp", description=__doc__)
    top.add_argument("-v", "--verbose", action="store_true", help="log what each component does")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="a whole run: router, env server, agents and orchestrator")
    _add_experiment(run)
    mode = run.add_mutually_exclusive_group()
    mode.add_argument("--loopback", action="store_true", help="all components in this process, no network")
    mode.add_argument(
        "--fused",
        action="store_true",
        help="no components: each episode in one compiled loop in this process, the same results; "
        "built-in learners on a domain with a compiled transition, no checkpoints",
    )
    _add_timeout(run, 60.0)
    _add_spin(run)

    exp = sub.add_parser("experiment", help="the paper's comparison: several algorithms on the same states")
    _add_experiment(exp, learner=False)
    exp.add_argument(
        "--algorithms", default="dooq,dql,maql,saql", help="comma-separated (default: %(default)s)"
    )
    mode = exp.add_mutually_exclusive_group()
    mode.add_argument("--loopback", action="store_true", help="each chunk in one process, no network")
    mode.add_argument(
        "--fused", action="store_true", help="each chunk in one process, fused (see moomdp run --help)"
    )
    exp.add_argument(
        "--chunk",
        help="trials per run, the unit of resumption: N, or ALGORITHM=N for one, comma-separated "
        "(default: 10 with --loopback or --fused; else every trial of an algorithm in one run)",
    )
    exp.add_argument(
        "--workers",
        type=int,
        help="runs at once, for the cores (default: 2 with --loopback or --fused; else 1, and a SAQL run "
        "beside it)",
    )
    _add_timeout(exp, 60.0)
    _add_spin(exp, "0 when runs go side by side, as by default; else 2")
    exp.set_defaults(trials=70, episodes=5000, time_limit=5000.0, out=Path("moomdp-experiment"))

    secure = sub.add_parser(
        "secure-config",
        help="credentials and access control for a run: a router config and one client config per component",
    )
    _add_experiment(secure)  # the run's roles, hence its agents, come from the same flags as run
    secure.set_defaults(out=Path("moomdp-access"))
    secure.add_argument(
        "--router-listen",
        required=True,
        metavar="ENDPOINT",
        help="where the router listens, e.g. tcp/0.0.0.0:7447",
    )
    secure.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="where the components reach the router (default: the --router-listen endpoint)",
    )

    router = sub.add_parser("router", help="a Zenoh router for the components to meet at")
    router.add_argument("--run-id", help="accepted as by every component, though one router serves every run")
    _add_bus(router, run_id=False)

    env = sub.add_parser("env-server", help="the environment server")
    agent = sub.add_parser("agent", help="one agent node")
    agent.add_argument(
        "--agent", required=True, help="agent id: one of the domain's agents (see moomdp domains), or saql"
    )
    _add_learner(agent, "a learner of your own (moomdp.learners.learner) this node may run, repeatable")
    for p in (env, agent):
        _add_bus(p)
        _add_timeout(p, 60.0)
        p.add_argument(
            "--state-dir",
            type=Path,
            default=Path("moomdp-state"),
            help="where this component writes its checkpoint parts (default: %(default)s)",
        )
        p.add_argument(
            "--resume",
            action="store_true",
            help="rejoin a run in progress: the orchestrator rolls it back to its last checkpoint",
        )

    orch = sub.add_parser("orchestrator", help="the orchestrator, which holds the run configuration")
    _add_experiment(orch)
    _add_bus(orch, run_id=False)
    _add_timeout(orch, 60.0)
    orch.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="resume the run whose --out was DIR from its last intact checkpoint",
    )

    watch = sub.add_parser("watch", help="show a live run in the terminal")
    _add_bus(watch)
    watch.add_argument("--trial", type=int, default=0, help="trial to show (default: %(default)s)")

    sub.add_parser("domains", help="the registered domains, their parameters, agents and learners")
    check = sub.add_parser("check-domain", help="check a domain against the domain interface's contract")
    check.add_argument("name", help="the registered domain")
    check.add_argument("--domain-arg", action="append", default=[], metavar="KEY=VALUE", help="a parameter")
    check.add_argument(
        "--transitions", type=int, default=5000, help="random transitions to check (default: %(default)s)"
    )
    check.add_argument("--seed", type=int, default=0, help="seed of the episodes (default: %(default)s)")

    plot = sub.add_parser("plot", help="the learning curves of a results.csv")
    plot.add_argument("results", type=Path)
    plot.add_argument("--reference", action="store_true", help="overlay the domain's published curves")
    plot.add_argument(
        "--domain",
        help="whose published curves: by default the domain of the config.json beside it, else goldmine",
    )
    plot.add_argument("-o", "--output", type=Path, default=Path("learning_curves.png"))
    return top


def _spin(args: argparse.Namespace) -> float | None:
    """``--spin-ms`` in seconds, None if not given.

    Raises:
        ConfigError: it is negative.
    """
    if args.spin_ms is not None and args.spin_ms < 0:
        raise ConfigError(f"--spin-ms must be at least 0, not {args.spin_ms:g}")
    return None if args.spin_ms is None else args.spin_ms / 1000


def _spin_flags(args: argparse.Namespace, default_ms: float | None = None) -> list[str]:
    """``--spin-ms`` as given, else ``default_ms`` if any, for the processes a command
    starts."""
    ms = default_ms if _spin(args) is None else args.spin_ms
    return [] if ms is None else ["--spin-ms", f"{ms:g}"]


def _check_flags(args: argparse.Namespace) -> None:
    """What argparse cannot check, before any work starts.

    Raises:
        ConfigError: a flag's value cannot work.
    """
    if hasattr(args, "trials") and not getattr(args, "resume", None):
        config_from_args(args)  # the run's own checks, before --out is made
    if getattr(args, "timeout", 1) <= 0:
        raise ConfigError(f"--timeout must be above 0, not {args.timeout:g}")
    if getattr(args, "spin_ms", None) is not None:
        _spin(args)
    if getattr(args, "agent", None) is not None and not RUN_ID.match(args.agent):
        raise ConfigError(f"agent id {args.agent!r} must be 1-64 of A-Z a-z 0-9 _ -")
    out = getattr(args, "out", None)
    if out is not None and not getattr(args, "resume", None):
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out} is a file, not a directory")
        out.mkdir(parents=True, exist_ok=True)  # now, not after the run: a bad path loses nothing
    if args.command == "plot":
        from matplotlib.figure import Figure

        formats = Figure().canvas.get_supported_filetypes()
        if args.output.suffix.lstrip(".").lower() not in formats:
            raise ConfigError(
                f"cannot write {args.output}: the file name must end in one of "
                f"{', '.join('.' + f for f in sorted(formats))}"
            )


def _open_bus(args: argparse.Namespace, mode: str = "client", lockstep: bool = True):
    """A bus factory from the command's flags; one outside the lockstep (a viewer) does
    not poll unless told to. A component given endpoints to listen on and none to
    connect to is the router the others connect to."""
    from moomdp.runtime.zenoh_bus import DEFAULT_ENDPOINT, SPIN, ZenohBus, zenoh_config

    if args.listen and not args.connect and not args.zenoh_config:
        mode = "router"
    connect = args.connect or ([] if args.zenoh_config or mode == "router" else [DEFAULT_ENDPOINT])
    listen = args.listen or ([DEFAULT_ENDPOINT] if mode == "router" and not args.zenoh_config else [])
    spin = _spin(args)
    if spin is None:
        spin = SPIN if lockstep else 0.0
    return lambda: ZenohBus(zenoh_config(mode, connect, listen, args.zenoh_config), spin)


def _report(rows, config: RunConfig, out: Path) -> None:
    from moomdp.core.results import curves

    metrics = {m: curves(rows, m) for m in ("discounted_return", "steps", "qtable_entries")}
    for algorithm in config.algorithms if rows else ():
        last = {m: points[algorithm][-1] for m, points in metrics.items()}
        print(
            f"{algorithm} after {last['steps'][0]} episodes, {last['steps'][3]} trials "
            f"(mean ± 95% CI): discounted return {last['discounted_return'][1]:.1f} ± "
            f"{last['discounted_return'][2]:.1f}, steps {last['steps'][1]:.1f} ± {last['steps'][2]:.1f}, "
            f"Q-table entries {last['qtable_entries'][1]:.0f}"
        )
    if not rows:
        print(
            f"no evaluation episode ran: the first comes after --eval-every {config.eval_every} "
            f"learning episodes, and the run had {config.episodes}"
        )
    summary = json.loads((out / "summary.json").read_text())
    print(f"{summary['env_steps']} environment steps at {summary['env_steps_per_second']} steps/s")
    print(f"wrote results.csv, config.json, summary.json and learning_curves.png in {out}/")


def _progress(config: RunConfig):
    from moomdp.app.progress import progress
    from moomdp.core.schedule import trial_schedule

    total = config.slots * len(trial_schedule(config))
    return progress(total, f"{config.algorithm} {config.trials} trials")


def _cmd_run(args: argparse.Namespace) -> None:
    config = config_from_args(args)
    if args.fused:
        from moomdp.app.outputs import write_outputs
        from moomdp.runtime.fused import FusedRun

        fused = FusedRun(config)
        with _progress(config) as bar:
            fused.run(bar)
        write_outputs(args.out, config, fused.rows, fused.summary())
        rows = fused.rows
    elif args.loopback:
        from moomdp.app.launch import run_loopback
        from moomdp.app.outputs import write_outputs

        with _progress(config) as bar:
            orch = run_loopback(config, args.timeout, bar, args.out)
        write_outputs(args.out, config, orch.rows, orch.summary())
        rows = orch.rows
    else:
        from moomdp.app.launch import run_processes
        from moomdp.core.results import read_results

        run_processes(config, args.out, args.timeout, bus_flags=_spin_flags(args))
        rows = read_results(args.out / "results.csv")
    _report(rows, config, args.out)


def _cmd_experiment(args: argparse.Namespace) -> None:
    from moomdp.app.experiment import LOOPBACK_WORKERS, PAIRED, chunk_sizes, default_spin_ms, run_experiment

    base = config_from_args(args)
    algorithms = [a for a in args.algorithms.split(",") if a]
    unknown = [a for a in algorithms if a not in ALGORITHMS]
    if unknown or not algorithms:
        raise ConfigError(f"unknown algorithms {', '.join(unknown)} (choose from {', '.join(ALGORITHMS)})")
    in_process = args.loopback or args.fused
    chunk = chunk_sizes(args.chunk, algorithms, base.trials, in_process)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers must be at least 1")
    workers = args.workers or (LOOPBACK_WORKERS if in_process else PAIRED)
    mode = ["--loopback"] if args.loopback else ["--fused"] if args.fused else []
    flags = [*mode, "--timeout", str(args.timeout), *_spin_flags(args, default_spin_ms(in_process, workers))]
    run_experiment(base, algorithms, args.out, chunk, workers, flags)


def _cmd_orchestrator(args: argparse.Namespace) -> None:
    from moomdp.app.launch import run_on_zenoh
    from moomdp.app.outputs import write_outputs
    from moomdp.runtime.orchestrator import Orchestrator

    if args.resume:
        args.out = args.resume
        try:
            config = RunConfig.from_dict(json.loads((args.out / "config.json").read_text()))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot resume from {args.out}: {exc}") from None
    else:
        config = config_from_args(args)
        if config.checkpoint_every:  # what --resume reads back
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")

    def make(bus):
        return Orchestrator(
            bus, config, args.timeout, bar, args.out / "checkpoints", resume=bool(args.resume)
        )

    with _progress(config) as bar:
        # The orchestrator hears from the lockstep once per episode end, not per step:
        # polling would only take cores from the env server and the agents.
        orch = run_on_zenoh(make, _open_bus(args, lockstep=False))
    write_outputs(args.out, config, orch.rows, orch.summary())


def _cmd_env(args: argparse.Namespace) -> None:
    from moomdp.app.launch import run_on_zenoh
    from moomdp.runtime.env_server import EnvServer

    run_on_zenoh(lambda bus: EnvServer(bus, args.run_id, args.timeout, args.state_dir), _open_bus(args))


def _cmd_agent(args: argparse.Namespace) -> None:
    from moomdp.core import compiled

    # before the kernels' modules are imported: an agent process then never loads numba
    why_not = compiled.load_ahead_of_time()
    if why_not:
        # a build older than the sources is an edited checkout's: say so; none at all is
        # a machine without a C compiler, which loses nothing but memory
        level = logging.WARNING if compiled.STALE in why_not else logging.INFO
        logging.getLogger("moomdp.agent").log(level, "kernels compiled just in time: %s", why_not)
    from moomdp.app.launch import run_on_zenoh
    from moomdp.runtime.agent_node import AgentNode

    run_on_zenoh(
        lambda bus: AgentNode(bus, args.run_id, args.agent, args.timeout, args.state_dir, args.learner),
        _open_bus(args),
    )


def _cmd_secure_config(args: argparse.Namespace) -> None:
    from moomdp.runtime.access import write_secure_setup

    config = config_from_args(args)
    write_secure_setup(
        args.out, config.run_id, config.agent_ids, args.router_listen, args.connect or args.router_listen
    )
    names = ["env-server", "orchestrator", *config.agent_ids, "watch"]
    print(f"wrote router.json5, credentials.txt and {', '.join(n + '.json5' for n in names)} in {args.out}/")
    print(f"start the router with: moomdp router --zenoh-config {args.out / 'router.json5'}")
    print(f"and each component with --zenoh-config {args.out}/<its id>.json5, e.g.")
    print(f"  moomdp agent --agent {config.agent_ids[0]} --run-id {config.run_id} "
          f"--zenoh-config {args.out / (config.agent_ids[0] + '.json5')}")  # fmt: skip


def _cmd_router(args: argparse.Namespace) -> None:
    import os
    import signal
    import threading

    bus = _open_bus(args, mode="router")()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        # With a timeout: the handler only runs once this thread wakes, and a SIGTERM
        # that the kernel hands to one of Zenoh's threads does not wake it.
        while not stop.wait(0.5):
            pass
    finally:
        # Zenoh's close can hang on a TLS link being torn down (about 1 run in 8 of
        # test_security's TLS test): a router told to stop must stop all the same.
        quit_anyway = threading.Timer(ROUTER_CLOSE_GRACE, os._exit, (0,))
        quit_anyway.daemon = True
        quit_anyway.start()
        # and should the close hold the GIL, so that the timer cannot run, SIGALRM's
        # default action ends the process from the kernel
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(2 * int(ROUTER_CLOSE_GRACE))
        bus.close()


def _cmd_watch(args: argparse.Namespace) -> None:
    from moomdp.app.watch import watch

    watch(_open_bus(args, lockstep=False), args.run_id, args.trial)


def _cmd_plot(args: argparse.Namespace) -> None:
    from moomdp.app.plotting import plot_curves
    from moomdp.core.results import read_results

    try:
        rows = read_results(args.results)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    reference = None
    if args.reference:
        from moomdp import domains

        name, beside = args.domain, args.results.parent / "config.json"
        if name is None and beside.exists():
            try:
                name = RunConfig.from_dict(json.loads(beside.read_text())).domain
            except (OSError, ValueError) as exc:
                raise ConfigError(f"{beside}: {exc}") from None
        try:
            reference = domains.get(name or "goldmine").reference
        except domains.DomainError as exc:
            raise ConfigError(str(exc)) from None
    plot_curves(rows, args.output, reference=reference)
    print(f"wrote {args.output}")


def _cmd_domains(args: argparse.Namespace) -> None:
    from moomdp import domains

    for name in domains.names():
        print("\n".join(domains.describe(name)))


def _cmd_check_domain(args: argparse.Namespace) -> None:
    from moomdp import domains
    from moomdp.testing import DomainCheckError, check_domain

    if args.transitions < 1:
        raise ConfigError("--transitions must be at least 1")
    try:
        domain = domains.make(args.name, parse_domain_args(args.domain_arg), RunConfig.gamma)
        checked = check_domain(domain, args.transitions, args.seed)
    except domains.DomainError as exc:
        raise ConfigError(str(exc)) from None
    except DomainCheckError as exc:
        raise ConfigError(f"check failed: {exc}") from None
    compiled = "its compiled transition against step()" if domain.coded(domain.codec()) else "step()"
    print(f"domain {args.name}: {checked} random transitions checked, {compiled} included: ok")


COMMANDS = {
    "domains": _cmd_domains,
    "check-domain": _cmd_check_domain,
    "run": _cmd_run,
    "experiment": _cmd_experiment,
    "secure-config": _cmd_secure_config,
    "router": _cmd_router,
    "env-server": _cmd_env,
    "agent": _cmd_agent,
    "orchestrator": _cmd_orchestrator,
    "watch": _cmd_watch,
    "plot": _cmd_plot,
}


def main(argv: list[str] | None = None) -> int:
    """Entry point; a user's mistake or a failed peer ends with one line on stderr."""
    from moomdp.learners.learner import LearnerError
    from moomdp.runtime.checkpoint import CheckpointError
    from moomdp.runtime.component import RunError
    from moomdp.runtime.zenoh_bus import BusError

    args = parser().parse_args(argv)
    # SIGTERM ends a command like Ctrl-C does: through its finally blocks, so the
    # processes it started are stopped too.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s"
    )
    try:
        _check_flags(args)
        COMMANDS[args.command](args)
    except (ConfigError, RunError, BusError, CheckpointError, LearnerError, OSError) as exc:
        print(f"moomdp {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"moomdp {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0
