"""``python -m hgdo.fly`` (the old path) and ``python -m hgdo.crazyflie.fly``."""
import sys

from .command import main

sys.exit(main())
