"""agent_node process: see the package modules."""
