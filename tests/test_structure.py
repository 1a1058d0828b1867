"""The env package's parts keep to their jobs: envs and tasks change the world only through its
public API, the two env classes share reset and step instead of one overriding the other, and
PyBullet's start-up lines stay out of what a run prints."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CALLERS = sorted((ROOT / "berry_env" / "envs").glob("*.py")) + sorted((ROOT / "berry_env" / "tasks").glob("*.py")) \
    + sorted((ROOT / "berry_env" / "perception").glob("*.py"))
WORLD_NAMES = {"world", "w"}


def _world_expressions(node: ast.AST) -> bool:
    """Whether ``node`` is ``world``/``w``, or an attribute chain through ``.world`` or ``.gripper``."""
    while isinstance(node, ast.Attribute):
        if node.attr in ("world", "gripper"):
            return True
        node = node.value
    return isinstance(node, ast.Name) and node.id in WORLD_NAMES


def test_envs_tasks_and_sensors_never_write_the_worlds_attributes_or_reach_past_its_api():
    found = []
    for path in CALLERS:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for t in ast.walk(target):
                    if isinstance(t, (ast.Attribute, ast.Subscript)) and _world_expressions(t.value):
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno} writes {ast.unparse(t)}")
            if isinstance(node, ast.Attribute) and _world_expressions(node.value) and (
                    node.attr.startswith("_") or node.attr == "gripper"):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} reads {ast.unparse(node)}")
    assert not found, "\n".join(found)


def test_harvest_and_pick_envs_share_reset_and_step_through_their_tasks():
    from berry_env.envs.base import BerryEnv
    from berry_env.envs.harvest_env import HarvestEnv
    from berry_env.envs.pick_env import BerryPickEnv
    from berry_env.tasks.harvest import HarvestTask
    from berry_env.tasks.pick import PickTask

    assert not issubclass(HarvestEnv, BerryPickEnv)
    for cls, task in ((BerryPickEnv, PickTask), (HarvestEnv, HarvestTask)):
        assert cls.task_class is task
        for name in ("reset", "step", "render", "close", "observation"):
            assert name not in vars(cls), f"{cls.__name__} overrides {name}"
            assert getattr(cls, name) is getattr(BerryEnv, name)


def test_the_world_module_holds_no_sensor_model_or_damage_rule():
    """The camera's detection model is in berry_env.perception.camera, the damage rules in
    berry_env.tasks.rules; the world only casts rays and reports contacts and releases."""
    from berry_env.sim import world

    for name in ("Detection", "EpisodeState", "CAMERA_OFFSET", "OCCLUSION_RAYS", "AmbientLight", "read_counts"):
        assert not hasattr(world, name), name
    for name in ("_detect", "detect", "ir_sample", "_check_press", "_check_stems", "_check_released", "state"):
        assert not hasattr(world.BerryWorld, name), name


@pytest.mark.parametrize("argv", [["episodes", "--episodes", "1"]])
def test_the_cli_prints_no_pybullet_start_up_lines(argv, tmp_path):
    run = subprocess.run([sys.executable, "-m", "berry_cli", *argv], capture_output=True, text=True, cwd=tmp_path,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "| berry_env/PickDense-v0 | oracle |" in run.stdout
    for line in ("pybullet build time", "argv[0]="):
        assert line not in run.stdout and line not in run.stderr, (line, run.stdout[-500:], run.stderr[-500:])
