"""`python -m dualmp.cli ...`: the same as the `dualmp` console script."""
import sys

from . import main

sys.exit(main())
