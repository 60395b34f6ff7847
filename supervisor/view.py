"""Open a run's Rerun recording in the viewer (``baltazar view [FILE]``).

The recorder writes ``{out_dir}/{run_id}.rrd``, and ``{run_id}.part<N>.rrd`` for every later instance in
the same run (after a restart or a swap); all parts share one recording id, so the viewer shows them
merged as one recording when they are opened together, which :func:`open_viewer` does.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

_RRD = re.compile(r"^(?P<run>.+?)(?:\.part(?P<part>\d+))?\.rrd$")


def _run_and_part(path: Path) -> tuple[str, int]:
    m = _RRD.match(path.name)
    if m is None:
        return path.stem, 1
    return m["run"], int(m["part"] or 1)


def run_files(path: Path) -> list[Path]:
    """``path`` and the other parts of the same run next to it, in order (main file first)."""
    run, _ = _run_and_part(path)
    siblings = [p for p in path.parent.glob("*.rrd") if p.is_file() and _run_and_part(p)[0] == run]
    if path not in siblings:
        siblings.append(path)
    return sorted(siblings, key=lambda p: _run_and_part(p)[1])


def newest_recording(out_dir: Path) -> Path | None:
    """The most recently written ``.rrd`` in ``out_dir`` (None if there is none, or no such folder)."""
    if not out_dir.is_dir():
        return None
    files = [p for p in out_dir.glob("*.rrd") if p.is_file()]
    return max(files, key=lambda p: (p.stat().st_mtime_ns, p.name), default=None)


def rerun_executable() -> str:
    """The ``rerun`` binary of this environment (next to the Python running us), else the one on PATH."""
    name = "rerun.exe" if os.name == "nt" else "rerun"
    beside = Path(sys.executable).parent / name  # not resolved: a venv's python is a symlink
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    found = shutil.which("rerun")
    if found is None:
        raise ValueError("the rerun viewer was not found next to this Python or on PATH (install rerun-sdk)")
    return found


def viewer_command(path: Path | Sequence[Path]) -> list[str]:
    """The command line that opens one recording file, or several shown together."""
    paths = [path] if isinstance(path, Path) else list(path)
    return [rerun_executable(), *(str(p) for p in paths)]


def resolve_recording(path: Path | None, out_dir: Path) -> Path:
    """The file to show: ``path`` if given, else the newest recording; a readable ValueError if none."""
    if path is None:
        newest = newest_recording(out_dir)
        if newest is None:
            raise ValueError(f"no recordings in {out_dir}/ yet: start a run first, or pass a .rrd file")
        return newest
    if not path.exists():
        raise ValueError(f"recording not found: {path}")
    if not path.is_file():
        raise ValueError(f"not a recording file: {path}")
    return path


def open_viewer(path: Path | None, out_dir: Path) -> int:
    """Run the Rerun viewer on a recording (the newest in ``out_dir`` if ``path`` is None) and all the
    other parts of its run; blocks until the viewer is closed and returns its exit status."""
    cmd = viewer_command(run_files(resolve_recording(path, out_dir)))
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return 130
