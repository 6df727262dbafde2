import sys

from waterborne.cli import main

sys.exit(main())
