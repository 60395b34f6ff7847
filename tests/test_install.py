"""The installed environment: headless OpenCV only, and the ``baltazar`` console script."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

OPENCV_DISTS = ("opencv-python", "opencv-python-headless", "opencv-contrib-python", "opencv-contrib-python-headless")


def installed(dist: str) -> bool:
    try:
        metadata.distribution(dist)
    except metadata.PackageNotFoundError:
        return False
    return True


def test_cv2_imports() -> None:
    import cv2

    assert cv2.__version__


def test_cv2_has_no_gui_backend() -> None:
    import cv2

    info = cv2.getBuildInformation()
    gui = re.search(r"^\s*GUI:\s*(\S+)", info, re.MULTILINE)
    if gui is not None:
        assert gui.group(1) == "NONE", f"OpenCV was built with a GUI backend: {gui.group(1)}"
    with pytest.raises(cv2.error):  # and a window is impossible
        cv2.namedWindow("baltazar-test")


def test_only_the_headless_opencv_is_installed() -> None:
    present = [d for d in OPENCV_DISTS if installed(d)]
    assert present == ["opencv-python-headless"], f"OpenCV distributions installed: {present}"


def test_cv2_comes_from_the_headless_distribution() -> None:
    import cv2

    files = metadata.distribution("opencv-python-headless").files or []
    assert any(f.parts[0] == "cv2" for f in files)
    owners = metadata.packages_distributions().get("cv2", [])
    assert owners == ["opencv-python-headless"], owners
    assert Path(cv2.__file__).resolve().is_relative_to(
        Path(metadata.distribution("opencv-python-headless").locate_file("")).resolve()
    )


def script_path() -> Path:
    name = "baltazar.exe" if os.name == "nt" else "baltazar"
    return Path(sys.executable).parent / name  # not resolved: a venv's python is a symlink


def test_console_script_is_installed() -> None:
    path = script_path()
    assert path.is_file(), f"no {path}: is the project installed (pip install -e .)?"
    assert os.access(path, os.X_OK)
    scripts = {ep.name: ep.value for ep in metadata.entry_points(group="console_scripts")}
    assert scripts.get("baltazar") == "supervisor.cli:main"


def test_console_script_help_runs() -> None:
    path = script_path()
    if not path.is_file():
        pytest.fail(f"no {path}: is the project installed (pip install -e .)?")
    result = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=120,
                            cwd=Path(__file__).parent)
    assert result.returncode == 0, result.stderr
    assert "Usage: baltazar" in result.stdout
    for command in ("run", "status", "swap", "view", "actor", "bench"):
        assert command in result.stdout
