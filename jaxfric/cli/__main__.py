"""`python -m jaxfric.cli`."""

import sys

from . import main


sys.exit(main())
