"""`python -m bridge ...` = `pioneer-bridge ...`."""

import sys

from .cli import main

sys.exit(main())
