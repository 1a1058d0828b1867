"""A SubprocVecEnv worker killed mid-training: a clear error, no stray processes, and the run
resumes from its last checkpoint with the command that the error gives."""

import json
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import yaml

import berry_env  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
TOTAL, CHECKPOINT_EVERY, KILL_AT, ROLLOUT = 1024, 256, 600, 2 * 64  # ROLLOUT: n_envs * n_steps


def _tiny_config(tmp_path):
    cfg = {
        "algo": "ppo", "env_id": "berry_env/PickIsolated-v0", "n_envs": 2, "vec_env": "subproc", "seed": 3,
        "eval_seed": 900000, "eval_episodes": 1, "eval_freq": 10 * TOTAL,  # no evaluation: not what is tested
        "checkpoint_freq": CHECKPOINT_EVERY, "total_timesteps": TOTAL,
        "policy_kwargs": {"net_arch": [16, 16]}, "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
        "out_dir": str(tmp_path / "run"),
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _pid_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie is not running
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.slow
def test_killed_worker_gives_a_clear_error_and_the_run_resumes_from_its_last_checkpoint(tmp_path, monkeypatch,
                                                                                         capsys):
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    import agents.training.train as train_mod

    class KillWorker(BaseCallback):
        """SIGKILLs training worker 1 (a real process, from outside it) once past KILL_AT steps."""

        victim = None

        def _on_step(self) -> bool:
            if self.victim is None and self.num_timesteps >= KILL_AT:
                venv = self.training_env
                while not hasattr(venv, "processes"):
                    venv = venv.venv
                proc = venv.processes[1]
                self.victim, self.killed_at = proc.pid, self.num_timesteps
                os.kill(proc.pid, signal.SIGKILL)
                proc.join(10)  # dead before the next step is sent to it
                assert proc.exitcode == -signal.SIGKILL
            return True

    venvs, caught, killer = [], {}, KillWorker()
    real_build, real_train = train_mod.build_vec_env, train_mod.train

    def recording_build(*args, **kwargs):
        venvs.append(real_build(*args, **kwargs))
        return venvs[-1]

    def train_with_killer(*args, **kwargs):
        try:
            return real_train(*args, callbacks=[killer], **kwargs)
        except train_mod.WorkerCrashedError as exc:
            caught["exc"] = exc
            raise

    monkeypatch.setattr(train_mod, "build_vec_env", recording_build)
    monkeypatch.setattr(train_mod, "train", train_with_killer)
    config = _tiny_config(tmp_path)
    run = tmp_path / "run"
    rc = train_mod.main(["--config", str(config), "--no-progress"])

    # the error: its type, and a message naming the worker, how it died, the step, the checkpoint, the command
    assert rc == 1 and killer.victim is not None
    exc = caught["exc"]
    assert isinstance(exc, train_mod.WorkerCrashedError) and isinstance(exc, RuntimeError)
    assert isinstance(exc.__cause__, (EOFError, BrokenPipeError, ConnectionResetError))
    last = run / "checkpoints" / "model_512_steps.zip"  # the last one before KILL_AT (256, 512)
    assert exc.checkpoint == last and last.is_file()
    assert exc.dead == [("training worker 1 of 2", killer.victim, -signal.SIGKILL)]
    assert killer.killed_at <= exc.timestep < killer.killed_at + ROLLOUT
    err = capsys.readouterr().err
    print(err)  # shows the message with pytest -s
    assert err.startswith("berry train: error: SubprocVecEnv worker died")
    for text in (f"training worker 1 of 2 (pid {killer.victim}) killed by signal 9 (SIGKILL)",
                 f"at about timestep {exc.timestep} of {TOTAL}", f"Last checkpoint: {last} (512 steps)",
                 exc.resume_command):
        assert text in err, text
    resumed = tmp_path / "run-resumed"
    assert exc.resume_command == shlex.join(["berry", "train", "--config", str(config), "--resume", str(last),
                                             "--total-timesteps", str(TOTAL - 512), "--out", str(resumed)])

    # no worker left running: neither the survivor nor the evaluation env's worker
    assert len(venvs) == 2 and all(v.closed for v in venvs)
    procs = [p for v in venvs for p in v.processes]
    assert len(procs) == 3 and not any(p.is_alive() for p in procs)
    assert not [p.pid for p in procs if _pid_running(p.pid)]
    assert not list(run.glob("model.zip"))  # the crashed run did not pretend to finish
    assert list((run / "tb").glob("*/events.out.tfevents.*"))

    # resume with the very command the error gave, through the CLI
    berry = Path(sys.executable).with_name("berry")
    argv = shlex.split(exc.resume_command)
    cmd = [str(berry), *argv[1:]] if berry.is_file() else [sys.executable, "-m", "berry_cli", *argv[1:]]
    env = dict(os.environ, CI="true")
    proc = subprocess.run(cmd, check=False, cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # it went on from the checkpoint's 512 steps (not from 0) to the run's TOTAL, PPO rounding up to a rollout
    info = json.loads((resumed / "training.json").read_text())
    assert info["resumed_from"] == str(last)
    steps = PPO.load(resumed / "model.zip", device="cpu").num_timesteps
    assert TOTAL <= steps < TOTAL + ROLLOUT and info["env_steps"] == steps
    resumed_ckpts = sorted(int(p.stem.split("_")[1]) for p in (resumed / "checkpoints").glob("model_*_steps.zip"))
    assert resumed_ckpts and resumed_ckpts[0] == 512 + CHECKPOINT_EVERY and resumed_ckpts[-1] <= steps
