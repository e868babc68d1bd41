"""What every command line shares; imports nothing of hgdo, so any module may use it."""
from __future__ import annotations

import pathlib
from typing import Optional


def check_out_folder(ap, out: Optional[pathlib.Path]) -> None:
    """--out must be a folder we can create or write: checked before anything runs (a real
    write: os.access says yes to root anywhere). Also hgdo-fly's check."""
    if out is None:
        return
    import tempfile
    probe = out
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        ap.error(f"--out {out}: {probe} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        ap.error(f"--out {out}: cannot write in {probe} ({exc.strerror or exc})")
