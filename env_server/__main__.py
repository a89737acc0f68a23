import sys

from moomdp.cli import main

sys.exit(main(["env-server", *sys.argv[1:]]))
