"""``python -m orchestrator`` is ``moomdp orchestrator``: the orchestrator, whose
component is :mod:`moomdp.runtime.orchestrator`."""
