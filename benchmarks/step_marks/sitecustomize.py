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
    # (one named with "()" makes the calls it returns: those are marked)
    "moomdp.runtime.env_server": [
        ("EnvServer", "_publish _publish_tick", None, "state"),  # the state goes out (older code: the latter)
        ("EnvServer", "_on_action", "answer", None),
    ],
    "moomdp.runtime.agent_node": [("AgentNode", "_on_state", "received", "published")],
    "moomdp.learners.agent": [("LearningAgent", "message_tick() observe_message", "learn", "learned")],
    "moomdp.runtime.zenoh_bus": [("ZenohBus", "publish", "put", "put-done")],
}
marks = []
ident = [""]


def marked(inner, before, after, key_of=lambda args: ""):
    def call(*args, **kw):
        if before:
            who = key_of(args).rsplit("/", 1)[-1]
            marks.append((before, who, time.monotonic_ns(), time.thread_time_ns()))
        result = inner(*args, **kw)
        if after:
            marks.append((after, "", time.monotonic_ns(), time.thread_time_ns()))
        return result

    return call


def wrap(cls, name, before, after):
    if name.endswith("()"):
        name = name[:-2]
        inner = getattr(cls, name)

        def maker(self, *args, **kw):
            return marked(inner(self, *args, **kw), before, after)

        setattr(cls, name, maker)
        return
    # the answer's key names its agent
    call = marked(getattr(cls, name), before, after, lambda args: args[1] if name == "_on_action" else "")

    def method(self, *args, **kw):
        ident[0] = getattr(self, "ident", "") or ident[0]
        return call(self, *args, **kw)

    setattr(cls, name, method)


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
                name = next((n for n in names.split() if hasattr(getattr(module, cls), n.rstrip("()"))), None)
                if name:
                    wrap(getattr(module, cls), name, before, after)

        spec.loader.exec_module = patched
        return spec


sys.meta_path.insert(0, Wrapping())


@atexit.register
def dump():
    if marks and ident[0]:
        np.save(os.path.join(STAMPS, f"{ident[0]}-{os.getpid()}.npy"), np.array(marks, dtype=object))
