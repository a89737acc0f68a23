"""The distributed runtime: the bus (loopback and Zenoh), the component model,
checkpoints, access control and the three components' logic (env server, agent
node, orchestrator). Imports :mod:`moomdp.core`, :mod:`moomdp.learners`, and never
:mod:`moomdp.app`."""
