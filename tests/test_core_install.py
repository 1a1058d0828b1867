"""``berry --help``, ``berry demo`` and ``berry episodes`` need only the core install (gymnasium,
pybullet, numpy, PyYAML): run with the extras' packages made unimportable, and, in the slow tier,
in a fresh virtual environment that ``pip install .`` made without extras."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

EXTRAS = ("torch", "stable_baselines3", "sb3_contrib", "scipy", "ray", "matplotlib", "tqdm", "imageio", "rl_zoo3",
          "optuna", "tensorboard", "pandas", "panda_gym", "rich", "minari", "h5py", "d3rlpy")
"""The top-level packages that only the install extras bring."""

PACKAGE_FILES = ("pyproject.toml", "README.md", "LICENSE", "berry_env", "baselines", "agents", "berry_cli", "configs")
"""What ``pip install .`` builds the package from (``berry_env/configs`` links to ``configs``)."""

COMMANDS = (["--help"], ["demo", "--berries", "2", "--episodes-per-env", "1"], ["episodes", "--episodes", "1"])

BLOCKER = f"""
import importlib.abc, runpy, sys
BLOCKED = {EXTRAS!r}

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{{name}} is not part of the core install")
        return None

sys.meta_path.insert(0, Blocker())
sys.argv = ["berry", *sys.argv[1:]]
from berry_cli import main
sys.exit(main())
"""


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: a[0])
def test_the_core_commands_import_no_extra(argv):
    proc = subprocess.run([sys.executable, "-c", BLOCKER, *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip()
    if argv[0] != "--help":
        assert "| berry_env/PickIsolated-v0 | oracle | 1 |" in proc.stdout


def test_the_blocker_blocks():
    proc = subprocess.run([sys.executable, "-c", BLOCKER.replace("from berry_cli import main", "import scipy")],
                          cwd=ROOT, capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode != 0 and "scipy is not part of the core install" in proc.stderr


@pytest.mark.slow
def test_a_fresh_core_install_runs_help_demo_and_episodes(tmp_path):
    """``pip install .`` (no extras, the pins of ``constraints.txt``) in a new virtual environment,
    outside the repository: the three commands run, and no extra's package is installed."""
    source = tmp_path / "source"  # a copy of what the package is built from: the build leaves the tree alone
    source.mkdir()
    for name in PACKAGE_FILES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / name, source / name)
    env_dir = tmp_path / "core"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    environ = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    pip = [str(python), "-m", "pip", "--disable-pip-version-check", "-q", "install", "-c", str(ROOT / "constraints.txt")]
    proc = subprocess.run([*pip, str(source)], capture_output=True, text=True, timeout=900, env=environ, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    present = subprocess.run([str(python), "-c", "import importlib.util as u; print([m for m in %r if u.find_spec(m)])"
                              % (EXTRAS,)], capture_output=True, text=True, cwd=tmp_path, env=environ, check=True)
    assert present.stdout.strip() == "[]", present.stdout
    for argv in COMMANDS:
        run = subprocess.run([str(env_dir / "bin" / "berry"), *argv], capture_output=True, text=True, cwd=tmp_path,
                             env=environ, timeout=300, check=False)
        assert run.returncode == 0, (argv, run.stderr[-3000:])
