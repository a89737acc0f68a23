"""orchestrator process: see the package modules."""
