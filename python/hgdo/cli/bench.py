"""``hgdo-bench``: the cost figures of the controller; the benchmark is ``hgdo.bench``."""
from ..bench import main  # noqa: F401
