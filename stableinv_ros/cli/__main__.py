"""``python -m stableinv_ros.cli``: the ``stableinv`` command."""
import sys

from . import main

sys.exit(main())
