import sys

from tamp.tools.cli import main

sys.exit(main())
