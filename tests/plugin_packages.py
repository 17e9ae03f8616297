"""Plugin controller packages installed with pip, as a user would, for the tests that use them.

``pip install --no-deps --no-build-isolation --no-index --target DIR`` builds each package from a
copy of its source (the checkout stays clean) with the venv's own setuptools, offline, into one
directory; the plugins are then visible to this process (``DIR`` on ``sys.path``) and to
subprocesses (``PYTHONPATH=DIR``) through their entry points alone, with nothing of seagrip
changed and the venv untouched.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "pd_squeeze"  # the tutorial's controller
FAULTY = ROOT / "tests" / "plugins" / "faulty"  # plugins that fail on purpose


def pip_install(projects: list[Path], work: Path) -> Path:
    """Install ``projects`` into ``work/site`` with pip; returns that directory."""
    sources = []
    for project in projects:
        copy = work / "src" / project.name
        shutil.copytree(project, copy, ignore=shutil.ignore_patterns("build", "*.egg-info"))
        sources.append(str(copy))
    site = work / "site"
    command = [
        sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
        "--no-deps", "--no-build-isolation", "--no-index", "--target", str(site), *sources,
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        hint = ""
        if "bdist_wheel" in done.stdout + done.stderr:
            hint = (
                "this venv's setuptools cannot build wheels offline: install the dev extra "
                "(`pip install -e '.[dev]'`, as `make .venv/.installed` does), which brings "
                "setuptools>=77\n"
            )
        raise RuntimeError(f"pip install failed: {hint}{done.stdout}\n{done.stderr}")
    return site
