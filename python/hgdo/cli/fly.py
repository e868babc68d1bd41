"""``hgdo-fly``: fly a Crazyflie (or the simulated one) with hgdo; the tool is
``hgdo.crazyflie.fly``."""
from ..crazyflie.fly import main  # noqa: F401
