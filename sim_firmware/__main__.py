"""`python -m sim_firmware` = `pioneer-sim`."""

import sys

from .cli import main

sys.exit(main())
