"""`python -m dlcc_sym.cli`: the `dlcc` command."""

import sys

from . import main

sys.exit(main())
