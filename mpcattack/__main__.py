import sys

from mpcattack.cli import main

sys.exit(main())
