"""The definitions every other part builds on: the MOO-MDP formalism, the domain
interface and registry, the wire format, seeding, the learners' roles and the run
configuration. Pure: no process, network or learner code; it imports no other
sub-package (the registry finds the built-in domains by name)."""
