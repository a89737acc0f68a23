"""What learns: DOO-Q and the baselines as compiled kernels over Q-table rows, one
agent over all its trials, and the interface for a learner of your own. Imports only
:mod:`moomdp.core`."""
