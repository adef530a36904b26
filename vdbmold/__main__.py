import sys

from vdbmold.cli import main

sys.exit(main())
