"""Marks of a distributed step, for ``benchmarks/step_timing.py``: on the path of a run's
processes (with ``MOOMDP_STAMPS`` set to a directory), it wraps the env server's and the
agent nodes' handlers as their modules load and, at exit, saves each process's marks
(mark, agent, CLOCK_MONOTONIC ns) to ``MOOMDP_STAMPS/<component>-<pid>.npy``."""

import atexit
import importlib.abc
import importlib.machinery
import os
import sys
import time

import numpy as np

STAMPS = os.environ["MOOMDP_STAMPS"]
WRAP = {  # module -> (class, method, when, mark)
    "moomdp.runtime.env_server": [
        ("EnvServer", "_publish_tick", "after", "state"),
        ("EnvServer", "_on_action", "before", "answer"),
    ],
    "moomdp.runtime.agent_node": [
        ("AgentNode", "_on_state", "before", "received"),
        ("AgentNode", "_on_state", "after", "published"),
    ],
}
marks = []


def wrap(cls, name, when, mark):
    inner = getattr(cls, name)

    def wrapper(self, *args):
        if when == "before":
            marks.append((mark, getattr(self, "ident", ""), args[0] if args else "", time.monotonic_ns()))
        result = inner(self, *args)
        if when == "after":
            marks.append((mark, getattr(self, "ident", ""), "", time.monotonic_ns()))
        return result

    setattr(cls, name, wrapper)


class Wrapping(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if fullname not in WRAP:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        exec_module = spec.loader.exec_module

        def patched(module):
            exec_module(module)
            for cls, name, when, mark in WRAP[fullname]:
                wrap(getattr(module, cls), name, when, mark)

        spec.loader.exec_module = patched
        return spec


sys.meta_path.insert(0, Wrapping())


@atexit.register
def dump():
    if marks:
        ident = marks[0][1] or "unknown"
        rows = [(m, key.rsplit("/", 1)[-1] if key else who, t) for m, who, key, t in marks]
        np.save(os.path.join(STAMPS, f"{ident}-{os.getpid()}.npy"), np.array(rows, dtype=object))
