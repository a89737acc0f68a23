"""``moomdp watch``: a live terminal view of one trial of a run.

It joins like any component (a liveliness token under ``alive/watch/``, so the
orchestrator announces the configuration to it) but only listens: ``config``,
``view`` (the env server's droppable copy of the state messages, a few per second, so
a viewer that reads slowly or not at all holds no step back), ``result`` and
``control``. It keeps just the latest state.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import numpy as np

from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.protocol import STATE_COLUMNS, Keys, ProtocolError, columns, decode
from moomdp.runtime.bus import Bus

FRAME = 0.1


def watch(open_bus: Callable[[], Bus], run_id: str, trial: int, out=sys.stdout) -> None:
    """Show ``trial`` of run ``run_id`` until the run stops or Ctrl-C."""
    keys = Keys(run_id)
    view: dict = {"domain": None, "entry": None, "tick": 0, "results": [], "stopped": False}

    def on_config(key: str, payload: bytes) -> None:
        try:
            config = RunConfig.from_dict(decode(payload, "config", run_id).get("config"))
        except (ProtocolError, ConfigError):
            return
        domain = config.domain_model
        view["config"], view["domain"] = config, domain
        view["codec"] = domain.codec()

    def on_state(key: str, payload: bytes) -> None:
        codec = view.get("codec")
        if codec is None:
            return
        try:
            msg = decode(payload, "state", run_id)
            e = columns(msg, STATE_COLUMNS)
            objects = codec.decode(msg.get("objects"), len(e["trial"]))
        except ProtocolError:
            return
        for i in np.flatnonzero(e["trial"] == trial)[:1].tolist():
            fields = (e[name][i].item() for name in ("episode", "step", "evaluation", "reward", "done"))
            one = codec.pack({name: codes[i : i + 1] for name, codes in objects.items()})
            view["entry"], view["tick"] = (trial, *fields, one), msg.get("tick")

    def on_result(key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, "result", run_id)
        except ProtocolError:
            return
        entries = msg.get("trials")
        view["results"] += [e for e in entries if _result_row(e, trial)] if isinstance(entries, tuple) else []
        del view["results"][:-5]

    def on_control(key: str, payload: bytes) -> None:
        try:
            view["stopped"] = decode(payload, "control", run_id).get("cmd") in ("stop", "abort")
        except ProtocolError:
            return

    bus = open_bus()
    try:
        bus.subscribe(keys.config, on_config)
        bus.subscribe(keys.view, on_state)
        bus.subscribe(keys.result, on_result)
        bus.subscribe(keys.control, on_control)
        bus.declare_token(keys.alive("watch", f"watch-{os.getpid()}"))
        next_frame = 0.0
        while not view["stopped"]:
            bus.dispatch(FRAME / 2)
            if time.monotonic() >= next_frame:
                next_frame = time.monotonic() + FRAME
                out.write("\x1b[H\x1b[2J" + "\n".join(frame(view, run_id, trial)) + "\n")
                out.flush()
        out.write(f"run {run_id} ended\n")
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()


def _result_row(entry: object, trial: int) -> bool:
    """Whether ``entry`` is a result of ``trial`` as the env server sends them:
    (trial, episode, steps, return, discounted return, Q-table entries)."""
    return (
        isinstance(entry, tuple)
        and len(entry) == 6
        and entry[0] == trial
        and all(type(v) is int for v in entry[1:3])
        and all(type(v) is float for v in entry[3:])
    )


def frame(view: dict, run_id: str, trial: int) -> list[str]:
    """The text of one frame."""
    lines = [f"moomdp watch: run {run_id}, trial {trial}"]
    entry, domain = view["entry"], view["domain"]
    if domain is None or entry is None:
        return lines + ["waiting for the run..."]
    _, episode, step, evaluation, reward, done, objects = entry
    try:
        codes = view["codec"].decode(objects, 1)
        state = view["codec"].attributes({name: row[0] for name, row in codes.items()})
    except ProtocolError:
        return lines + ["(a state message with malformed objects)"]
    kind = "greedy evaluation" if evaluation else "learning"
    status = ("", " (terminal)", " (step cap)")[done] if done in (0, 1, 2) else ""
    lines += [
        f"tick {view['tick']}  episode {episode} ({kind})  step {step}  reward {reward:.2f}{status}",
        "",
    ]
    state = {name: [list(o) for o in objs] for name, objs in state.items()}
    lines += domain.render(state) + ["", "last episodes: episode steps return discounted"]
    lines += [f"  {e[1]:>6} {e[2]:>5} {e[3]:>7.1f} {e[4]:>9.2f}" for e in view["results"]]
    return lines
