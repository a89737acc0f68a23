import sys

from moomdp.cli import main

sys.exit(main(["orchestrator", *sys.argv[1:]]))
