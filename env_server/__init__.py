"""env_server process: see the package modules."""
