"""The package installs and imports as the brief asks."""

import subprocess
import sys


def test_import_berry_env_pulls_no_torch_or_sb3():
    code = (
        "import sys, berry_env, berry_env.gripper, berry_env.perception, berry_env.berry\n"
        "bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_three_packages_import():
    import agents  # noqa: F401
    import baselines  # noqa: F401
    import berry_env  # noqa: F401
