import sys

from moomdp.cli import main

sys.exit(main(["agent", *sys.argv[1:]]))
