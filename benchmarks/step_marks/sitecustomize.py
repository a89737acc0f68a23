"""Marks of a distributed step, for ``benchmarks/step_timing.py``: on the path of a run's
processes (with ``MOOMDP_STAMPS`` set to a directory), it wraps the env server's and the
agent nodes' handlers and the bus's publish as their modules load and, at exit, saves
each process's marks (mark, agent, CLOCK_MONOTONIC ns, the thread's CPU ns) to
``MOOMDP_STAMPS/<component>-<pid>.npy``."""

import atexit
import importlib.abc
import importlib.machinery
import os
import sys
import time

import numpy as np

STAMPS = os.environ["MOOMDP_STAMPS"]
WRAP = {  # module -> (class, methods, marks before and after, or None); the first method it has
    "moomdp.runtime.env_server": [
        ("EnvServer", "_publish _publish_tick", None, "state"),  # the state goes out (older code: the latter)
        ("EnvServer", "_on_action", "answer", None),
    ],
    "moomdp.runtime.agent_node": [("AgentNode", "_on_state", "received", "published")],
    "moomdp.learners.agent": [("LearningAgent", "observe_message", "learn", "learned")],
    "moomdp.runtime.zenoh_bus": [("ZenohBus", "publish", "put", "put-done")],
}
marks = []
ident = [""]


def wrap(cls, name, before, after):
    inner = getattr(cls, name)

    def wrapper(self, *args, **kw):
        ident[0] = getattr(self, "ident", "") or ident[0]
        if before:
            key = args[0] if name == "_on_action" else ""  # the answer's key names its agent
            marks.append((before, key.rsplit("/", 1)[-1], time.monotonic_ns(), time.thread_time_ns()))
        result = inner(self, *args, **kw)
        if after:
            marks.append((after, "", time.monotonic_ns(), time.thread_time_ns()))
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
            for cls, names, before, after in WRAP[fullname]:
                # another version's components may lack a method
                name = next((n for n in names.split() if hasattr(getattr(module, cls), n)), None)
                if name:
                    wrap(getattr(module, cls), name, before, after)

        spec.loader.exec_module = patched
        return spec


sys.meta_path.insert(0, Wrapping())


@atexit.register
def dump():
    if marks and ident[0]:
        np.save(os.path.join(STAMPS, f"{ident[0]}-{os.getpid()}.npy"), np.array(marks, dtype=object))
