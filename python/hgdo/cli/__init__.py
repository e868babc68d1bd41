"""The command-line entry points (``[project.scripts]`` in pyproject.toml): thin modules that
parse arguments and call the subpackages. ``common`` holds what they share and imports nothing
of hgdo; the others may import anything in hgdo and are imported by nothing but the old module
paths (``hgdo.sim`` is ``hgdo.cli.sim``).
"""
