import sys

from flatfloor.cli import main

sys.exit(main())
