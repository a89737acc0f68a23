import sys

from moomdp.cli import main

sys.exit(main())
