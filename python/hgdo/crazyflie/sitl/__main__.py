"""``python -m hgdo.sitl`` (the old path) and ``python -m hgdo.crazyflie.sitl``."""
import sys

from ...cli.sitl import main

sys.exit(main())
