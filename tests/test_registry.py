"""The policy registry (agents.inference.registry): the built-in names, SB3 model paths, registering more,
and the errors for what it does not know."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import berry_env  # noqa: F401  (registers the ids)
from agents.inference import registry
from agents.inference.registry import BUILTIN_POLICIES, make_policy, policy_names, register_policy
from agents.inference.scripted import HarvestBaseline, RandomPolicy

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def pick_env():
    env = gym.make("berry_env/PickIsolated-v0")
    yield env
    env.close()


@pytest.fixture
def clean_registry(monkeypatch):
    monkeypatch.setattr(registry, "_FACTORIES", dict(registry._FACTORIES))


def test_builtin_names_and_what_they_build(pick_env):
    from baselines import PaperController
    from baselines.oracle import OraclePolicy

    assert policy_names()[:6] == BUILTIN_POLICIES == ("baseline", "baseline-camera", "baseline-cameras", "random", "oracle",
                                                      "oracle-cameras")
    assert isinstance(make_policy("baseline", pick_env), PaperController)
    assert isinstance(make_policy("random", pick_env), RandomPolicy)
    assert isinstance(make_policy("oracle", pick_env), OraclePolicy)
    ctl = make_policy("baseline", pick_env, controller_overrides={"target_x_mm": 4.0})
    assert ctl.config.target_x_mm == pytest.approx(4.0)
    assert ctl.calibration is pick_env.unwrapped.ir_sensors.calibration
    harvest = gym.make("berry_env/Harvest-v0")
    try:
        assert isinstance(make_policy("baseline", harvest), HarvestBaseline)
    finally:
        harvest.close()


def test_the_camera_controller_names_the_observation_it_needs(pick_env):
    from baselines import PaperController

    assert registry.resolve_policy("baseline-camera").env_kwargs == {"obs_mode": "camera"}
    assert registry.resolve_policy("baseline").env_kwargs == {}
    with pytest.raises(ValueError, match="obs_mode='camera'"):
        make_policy("baseline-camera", pick_env)
    env = gym.make("berry_env/PickIsolated-v0", obs_mode="camera")
    try:
        ctl = make_policy("baseline-camera", env, controller_overrides={"camera_forgetting": 1.0})
        assert isinstance(ctl, PaperController) and ctl.camera_stream and ctl.config.camera_forgetting == 1.0
        obs, _ = env.reset(seed=0)
        with pytest.raises(ValueError, match="obs_mode='camera' observations"):
            ctl.predict(obs[:13])
    finally:
        env.close()
    # the evaluator builds the env the policy needs: the controller picks an isolated berry on the stream
    from agents.evaluation import evaluate

    result = evaluate("baseline-camera", "berry_env/PickIsolated-v0", 3, seed=10)
    assert result["damage_free_success_rate"] == 1.0


def test_the_evaluator_and_the_command_resolve_names_in_the_registry(clean_registry, capsys):
    from agents.evaluation import evaluator
    from berry_cli import cli

    assert evaluator.resolve_policy is registry.resolve_policy  # the evaluator resolves its names here
    register_policy("still", StayStill)
    assert cli.main(["eval", "--policy", "still", "--env", "berry_env/PickIsolated-v0", "--episodes", "1"]) == 0
    assert "| berry_env/PickIsolated-v0 | still | 1 |" in capsys.readouterr().out


def test_a_shipped_name_is_resolved_into_what_to_build():
    policies = ROOT / "agents" / "policies"
    fixtures = ROOT / "tests" / "data" / "policies"  # the residual test policies
    student = registry.resolve_policy(str(policies / "student_dense_cameras.zip"))
    assert (student.kind, student.algorithm, student.history, student.handover) == ("student", "ppo", 8, "paper_bottom_view")
    assert student.env_kwargs == {"obs_mode": "cameras"} and student.residual is None
    assert registry.resolve_policy(str(policies / "student_dense_cameras.zip"), {"handover": "none"}).handover == "none"
    residual = registry.resolve_policy(str(policies / "ppo_dense_privileged_backoff.zip"))
    assert residual.kind == "residual" and residual.env_kwargs == {"obs_mode": "privileged"}
    assert residual.residual == {"scale": 0.3, "base": "oracle", "gate": "after_backoff", "opening": True}
    tqc = registry.resolve_policy(str(fixtures / "tqc_dense_residual.zip"))
    assert (tqc.kind, tqc.algorithm, tqc.residual["base"]) == ("residual", "tqc", "controller")
    camera = registry.resolve_policy("baseline-camera", {"controller_overrides": None})
    assert (camera.kind, camera.env_kwargs, camera.options) == ("factory", {"obs_mode": "camera"}, {})
    rllib = registry.resolve_policy(str(fixtures / "rllib_ppo_isolated" / "checkpoint"))
    assert rllib.kind == "rllib"
    with pytest.raises(ValueError, match=r"handover is an option of a berry distill student"):
        registry.resolve_policy(str(fixtures / "ppo_dense_residual.zip"), {"handover": "paper"})
    with pytest.raises(ValueError, match=r"handover must be one of \['none', 'paper', 'paper_bottom_view'\], got 'later'"):
        registry.resolve_policy(str(policies / "student_dense_cameras.zip"), {"handover": "later"})
    with pytest.raises(ValueError, match=r"unknown policy backend 'gpu'"):
        registry.resolve_policy(str(fixtures / "ppo_dense_residual.zip"), {"backend": "gpu"})


def test_an_evaluation_reads_a_models_saved_config_once(monkeypatch):
    """From ``evaluate`` to the built policy, a student's saved config is read once, by
    ``resolve_policy``: its algorithm, env kwargs, history and hand-over come from there."""
    from agents.evaluation import evaluate
    from agents.inference import algorithms

    reads = []
    real = algorithms.model_config
    monkeypatch.setattr(algorithms, "model_config", lambda path: reads.append(path) or real(path))
    result = evaluate(str(ROOT / "agents" / "policies" / "student_dense_cameras.zip"), "berry_env/PickIsolated-v0", 1,
                      seed=9)
    assert result["episodes"] == 1 and len(reads) == 1, reads


def test_unknown_names_name_the_value_and_the_choices(pick_env):
    with pytest.raises(ValueError, match=r"unknown policy 'nope': choose one of \['baseline', 'baseline-camera', 'baseline-cameras', 'random', 'oracle', 'oracle-cameras'\]"):
        make_policy("nope", pick_env)
    with pytest.raises(ValueError, match=r"unknown policy 'no/such/model.zip': no such model file; choose one of"):
        make_policy("no/such/model.zip", pick_env)
    with pytest.raises(ValueError, match=r"policy 'oracle' takes no option\(s\) \['controller_overrides'\]"):
        make_policy("oracle", pick_env, controller_overrides={"target_x_mm": 4.0})
    with pytest.raises(ValueError, match=r"policy 'baseline' takes no option\(s\) \['backend'\]"):
        make_policy("baseline", pick_env, backend="torch")
    make_policy("oracle", pick_env, controller_overrides=None, backend=None)  # None: the defaults


class StayStill:
    def __init__(self, env, push: float = 0.0) -> None:
        self.action = np.full(env.action_space.shape, push, dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.action, state


def test_a_registered_policy_is_evaluated_by_name(clean_registry):
    from agents.evaluation import evaluate

    register_policy("still", StayStill)
    assert policy_names() == (*BUILTIN_POLICIES, "still")
    result = evaluate("still", "berry_env/PickIsolated-v0", 1, seed=3)
    assert result["policy"] == "still" and result["episodes"] == 1 and result["success_rate"] == 0.0
    env = gym.make("berry_env/PickIsolated-v0")
    try:
        assert make_policy("still", env, push=0.25).action[0] == pytest.approx(0.25)
        with pytest.raises(ValueError, match=r"policy 'still' takes no option\(s\) \['pull'\]; its options: \['push'\]"):
            make_policy("still", env, pull=1.0)
    finally:
        env.close()


def test_register_policy_refuses_what_it_cannot_name(clean_registry):
    with pytest.raises(ValueError, match="already registered"):
        register_policy("baseline", StayStill)
    register_policy("baseline", StayStill, replace=True)
    with pytest.raises(ValueError, match="SB3 model paths"):
        register_policy("mine.zip", StayStill)
    with pytest.raises(ValueError, match="non-empty string"):
        register_policy("", StayStill)
    with pytest.raises(TypeError, match="callable"):
        register_policy("thing", 3)


def test_a_model_zip_goes_through_the_portable_backend(pick_env, monkeypatch):
    from agents.inference.portable import PortablePolicy
    from agents.inference.residual import ResidualAgent

    monkeypatch.delenv("BERRY_POLICY_BACKEND", raising=False)
    path = ROOT / "tests" / "data" / "policies" / "ppo_dense_residual.zip"
    agent = make_policy(str(path), pick_env)
    assert isinstance(agent, ResidualAgent) and isinstance(agent.model, PortablePolicy)
    assert isinstance(make_policy(str(path.with_suffix("")), pick_env), ResidualAgent)  # PATH for PATH.zip


def test_a_module_attribute_policy_is_evaluated_in_worker_processes_too(tmp_path, monkeypatch):
    """``module:attribute`` names a factory that every process imports itself: the same records
    with two workers as with one, and the CLI takes it."""
    from agents.evaluation import evaluate
    from berry_cli import cli

    (tmp_path / "lab_policies.py").write_text(
        "import numpy as np\n\n"
        "class Rise:\n"
        "    \"\"\"Up for 10 steps, then the cut (the episode ends before its time limit).\"\"\"\n\n"
        "    def __init__(self, env):\n"
        "        self.steps = 0\n\n"
        "    def reset(self, index=0):\n"
        "        self.steps = 0\n\n"
        "    def predict(self, observation, state=None, episode_start=None, deterministic=True):\n"
        "        self.steps += 1\n"
        "        return np.array([0, 0, 1, -1, 1 if self.steps > 10 else -1], dtype=np.float32), state\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    one = evaluate("lab_policies:Rise", "berry_env/PickIsolated-v0", 2, seed=5, workers=1)
    two = evaluate("lab_policies:Rise", "berry_env/PickIsolated-v0", 2, seed=5, workers=2)
    assert [r["episode_hash"] for r in one["episodes_detail"]] == [r["episode_hash"] for r in two["episodes_detail"]]
    assert one["success_rate"] == 0.0 and all(r["steps"] == 11 for r in one["episodes_detail"])
    assert cli.main(["eval", "--policy", "lab_policies:Rise", "--env", "berry_env/PickIsolated-v0", "--episodes", "1"]) == 0
    for bad, match in (("lab_policies:Fall", "has no attribute 'Fall'"), ("no_such_module_x:Rise", "does not import")):
        with pytest.raises(ValueError, match=match):
            make_policy(bad, gym.make("berry_env/PickIsolated-v0"))


def test_shipped_zips_that_record_the_extractors_module_path_load_with_it():
    """The camera student trained on the ideal camera model (the network the shipped one starts
    from) pickles its features extractor's class by the module path ``agents.standardise``: it
    loads, and the class is ``agents.inference.standardise``'s; the shipped student loads too."""
    import base64
    import json
    import zipfile

    from agents.inference.algorithms import load_sb3_model
    from agents.inference.standardise import StandardisingExtractor

    old = ROOT / "agents" / "policies" / "starts" / "student_dense_cameras_ideal.zip"
    with zipfile.ZipFile(old) as z:
        kwargs = json.loads(z.read("data"))["policy_kwargs"][":serialized:"]
    assert b"agents.standardise" in base64.b64decode(kwargs)
    for path in (old, ROOT / "agents" / "policies" / "student_dense_cameras.zip"):
        model = load_sb3_model(str(path))
        assert type(model.policy.features_extractor) is StandardisingExtractor, path
