"""``python -m env_server`` is ``moomdp env-server``: the env server, whose component is
:mod:`moomdp.runtime.env_server`."""
