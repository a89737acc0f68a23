import sys

from moomdp.app.cli import main

sys.exit(main())
