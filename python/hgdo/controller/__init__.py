"""The controller: the float32 C core through cffi and the models of its equations.

Owns the bindings of csrc/ (``core``: ``Controller``, the numpy dtypes of the C structs, the
array steps; ``clib``: the loaded extension; ``_build_cffi``: the cffi builders of both
extensions), the parameters (``params``: ``Params``, the presets and the C struct conversion)
and the independent float64 model of the same equations (``reference``). It may import only
numpy, cffi and the extension itself: never ``hgdo.simulation``, ``hgdo.crazyflie`` or
``hgdo.cli``, which all build on it.
"""
