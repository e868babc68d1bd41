"""The Crazyflie side: the firmware adapter built for the host, the radio link, hgdo-fly and
the simulated Crazyflie.

Owns ``firmware`` (the out-of-tree controller adapter of firmware_patch/ compiled for the host
through cffi: the exact code the vehicle runs), ``link`` (the cflib radio link and its
parameter/log plumbing), ``crtp_toc`` and ``crtp_planner`` (the CRTP parameter/log tables of
contents and the high-level commander's trajectory memory), ``fly`` (the hgdo-fly tool) and
``sitl`` (the simulated Crazyflie, split by CRTP service). ``firmware`` may import only
``hgdo.controller``; the rest may import ``hgdo.controller``, ``hgdo.simulation`` and
``hgdo.cli.common``, never the other command lines.
"""
