"""The simulation: the controller flying a model of the vehicle.

Owns the float64 nonlinear plant and its sensing (``plant``), the Python closed loop at the
firmware's 1 kHz tick (``closed_loop``), the same loop inside C through the firmware adapter
(``fastsim``, ~50x faster), the Dryden turbulence (``dryden``), the named scenarios and
controllers (``scenarios``), the embedded default run (``default_run``), the paper
reproduction (``paper``) and the Monte Carlo envelope (``montecarlo``). It may import
``hgdo.controller`` and the host build of the firmware adapter (``hgdo.crazyflie.firmware``,
which itself imports only ``hgdo.controller``); never the radio side or ``hgdo.cli``.
"""
