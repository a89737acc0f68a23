"""What a user runs: the ``moomdp`` command, its flags, the wiring of a run (loopback
or processes), the experiment, plots, the live view and progress. The top of the
dependency order: nothing else imports it."""
