"""`python -m tpms_cad.cli`: the same as the tpms-cad command."""

import sys

from . import main

sys.exit(main())
