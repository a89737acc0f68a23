import sys

from moomdp.app.cli import main

sys.exit(main(["env-server", *sys.argv[1:]]))
