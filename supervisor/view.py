"""Open a run's Rerun recording in the viewer (``baltazar view [FILE]``).

The recorder writes ``{out_dir}/{run_id}.rrd``, and ``{run_id}.part<N>.rrd`` for every later instance in
the same run (after a restart or a swap); all parts share one recording id, so the viewer shows them
merged as one recording when they are opened together, which :func:`open_viewer` does.

Layout: each recording carries its blueprint (:mod:`actors.blueprint`: a tab per stage with the 3D scene,
both eyes, the gate's metrics and the learning curves), sent by the recorder when it starts, so the viewer
opens on it. A Baltazar recording written before that (no blueprint store in any part) gets the default
blueprint as a ``.rbl`` file beside it on the command line, for the time the viewer runs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

APPLICATION_ID = "baltazar"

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


def viewer_command(path: Path | Sequence[Path], blueprint: Path | None = None) -> list[str]:
    """The command line that opens one recording file, or several shown together (and a ``.rbl`` blueprint)."""
    paths = [path] if isinstance(path, Path) else list(path)
    return [rerun_executable(), *(str(p) for p in paths), *([str(blueprint)] if blueprint else [])]


def needs_blueprint(paths: Sequence[Path]) -> bool:
    """True for a Baltazar recording none of whose files holds a blueprint (one from before the recorder sent
    it); False if any does, for other applications' files, and for files that cannot be read (the viewer says
    what is wrong with them)."""
    from rerun.chunk import RrdReader

    apps, blueprints = set(), 0
    for path in paths:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a file without footer (hard kill) still opens
                reader = RrdReader(path)
                apps |= {store.application_id for store in reader.recordings()}
                blueprints += len(reader.blueprints())
        except Exception:  # noqa: BLE001 - anything unreadable is the viewer's to report
            return False
    return blueprints == 0 and apps == {APPLICATION_ID}


def write_default_blueprint(path: Path) -> Path:
    """The recorder's blueprint (one tab, no stages) as a ``.rbl`` file for :data:`APPLICATION_ID`."""
    from actors.blueprint import recording_blueprint

    recording_blueprint().save(APPLICATION_ID, path)
    return path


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
    files = run_files(resolve_recording(path, out_dir))
    with tempfile.TemporaryDirectory(prefix="baltazar-view-") as tmp:
        blueprint = write_default_blueprint(Path(tmp) / "baltazar.rbl") if needs_blueprint(files) else None
        try:
            return subprocess.call(viewer_command(files, blueprint))
        except KeyboardInterrupt:
            return 130
