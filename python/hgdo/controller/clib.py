"""The loaded cffi extension of the C core (``hgdo._hgdo_cffi``) and its status texts.

Imported by ``params`` (presets, validation) and ``core`` (the step); imports nothing of hgdo.
"""
try:
    from .._hgdo_cffi import ffi, lib
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        "hgdo's C extension (hgdo._hgdo_cffi) is not built: install the package with "
        "`pip install .` (or `pip install -e .`) from the repository root"
    ) from exc

STATUS_TEXT = {
    lib.HGDO_OK: "ok",
    lib.HGDO_ERR_NULL: "NULL pointer",
    lib.HGDO_ERR_PARAM: "invalid parameter",
    lib.HGDO_ERR_INPUT: "non-finite or out-of-range input (last valid output held, then cut)",
    lib.HGDO_ERR_OUTPUT: "non-finite output (held, then cut)",
    lib.HGDO_ERR_DT: "dt <= 0",
}
