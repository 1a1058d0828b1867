"""The package installs and imports as its README says."""

import subprocess
import sys


def test_import_berry_env_pulls_no_torch_or_sb3():
    code = (
        "import sys, berry_env, berry_env.gripper, berry_env.perception, berry_env.berry\n"
        "bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_packages_import():
    import agents  # noqa: F401
    import baselines  # noqa: F401
    import berry_cli  # noqa: F401
    import berry_env  # noqa: F401


def test_berry_command_is_berry_cli():
    from importlib.metadata import entry_points

    import berry_cli

    (berry,) = [e for e in entry_points(group="console_scripts") if e.name == "berry"]
    assert berry.value == "berry_cli:main" and berry.load() is berry_cli.main
    out = subprocess.run([sys.executable, "-m", "berry_cli", "--help"], check=True, capture_output=True,
                         text=True).stdout
    assert out.startswith("usage: berry ")
    for command in ("demo", "episodes", "record", "eval", "bench", "train", "paper"):
        assert command in out, command


def test_berry_command_runs_the_demo_parts(tmp_path):
    out = subprocess.run([sys.executable, "-m", "berry_cli", "episodes", "--episodes", "1"],
                         check=True, capture_output=True, text=True).stdout
    assert "| berry_env/PickDense-v0 | oracle | 1 |" in out
    gif = tmp_path / "ep.gif"
    subprocess.run([sys.executable, "-m", "berry_cli", "record", "--env", "berry_env/PickIsolated-v0",
                    "--out", str(gif), "--max-steps", "5"], check=True, capture_output=True)
    assert gif.stat().st_size > 1000
