import sys

from optsample.cli import main

sys.exit(main())
