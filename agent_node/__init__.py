"""``python -m agent_node`` is ``moomdp agent``: one agent node, whose component is
:mod:`moomdp.runtime.agent_node`."""
