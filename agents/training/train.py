"""``berry train --config configs/train/<name>.yaml``: train a stable-baselines3 policy.

Everything comes from the YAML (seeds, env id and kwargs, algorithm and its
hyperparameters, vectorisation, evaluation and checkpoint cadence) and is
saved beside the model as ``config.yaml``.  The run folder gets:

* ``model.zip``: the final model; ``checkpoints/``: periodic checkpoints;
* ``best/best_model.zip``: the best model on the held-out evaluation seeds;
* ``eval/evaluations.npz``: EvalCallback's log, with ``successes`` (``is_success``);
* ``tb/``: TensorBoard logs; ``monitor/``: Monitor CSVs with ``is_success``.

Training envs are seeded ``seed, seed + 1, ...`` (one per worker, each
continuing its own RNG), the evaluation env ``eval_seed`` (far from the
training seeds: held out), re-seeded before every evaluation so that each
evaluation replays the same episodes.  Workers are ``SubprocVecEnv`` processes started by
``forkserver`` (SB3's default), built from ``gym.make`` of the registered id; they poll their
pipe for ``worker_poll_s`` (default 2 ms) before they sleep on it
(``agents.training.vec_env.PollingSubprocVecEnv``: the same episodes, faster on a virtual machine;
``worker_poll_s: 0`` turns the polling off).  A worker that cannot build its env (a misspelt
env kwarg, say) stops the run with a ``WorkerEnvBuildError`` that gives the worker's own error.
``--resume CHECKPOINT.zip`` continues a run from a checkpoint.

A residual policy (``residual: true``) learns corrections to a scripted base policy's motion,
``residual_scale`` times its actions (``agents.inference.residual.ResidualWrapper``); ``residual_base`` names
the base: ``controller`` (the paper's controller, the default) or ``oracle`` (the privileged
oracle, for a privileged reference policy); ``residual_gate: after_backoff`` lets the correction act
only from the oracle's first back-off of an episode, and ``residual_opening: true`` corrects the
opening too (``agents.inference.residual``).

RL fine-tuning of a ``berry distill`` student: ``history: N`` wraps every env in Gymnasium's
``FrameStackObservation(env, N, padding_type="reset")`` and ``FlattenObservation`` (the student's
input, ``agents.inference.history.HistoryPolicy``); ``init_from: RUN/model.zip`` starts PPO from that
student's weights (its network and input standardisation; the value network is new);
``init_log_std`` sets the policy's log standard deviation, the exploration noise, at the start
(the distilled student's is PPO's initial 0, a standard deviation of half the action range); and
``value_warmup_steps`` keeps the policy's weights fixed for that many first steps, so that the
new value network learns the student's returns before the policy follows its advantages.

If a worker process dies during training (killed, out of memory, a segfault in the
simulator, an exception in the env), SB3 only sees a broken pipe (``EOFError``,
``BrokenPipeError``, ``ConnectionResetError``); :func:`train` turns that into a
:class:`WorkerCrashedError` that names the dead worker(s) and how they died, the
timestep reached, the last checkpoint and the command that resumes from it, after
closing the other workers and flushing the TensorBoard log.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import multiprocessing.connection
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path

import gymnasium as gym
import yaml

import berry_env  # noqa: F401
from agents.arguments import positive_int
from agents.inference.algorithms import algorithm_class
from agents.training.config import check_config_keys, with_overrides
from berry_env.config import load_yaml
from berry_env.vector import DEFAULT_POLL_S, PIPE_ERRORS, check_poll_s

TRAIN_KEYS = {
    "algo", "env_id", "env_kwargs", "n_envs", "vec_env", "seed", "eval_seed", "eval_episodes", "eval_freq",
    "total_timesteps", "checkpoint_freq", "residual", "residual_scale", "residual_base", "residual_gate", "residual_opening",
    "policy", "policy_kwargs",
    "hyperparams",
    "out_dir", "device", "torch_threads", "worker_poll_s", "history", "init_from", "init_log_std",
    "value_warmup_steps",
}
REQUIRED = {"algo", "env_id", "total_timesteps", "seed", "eval_seed"}


class WorkerCrashedError(RuntimeError):
    """A ``SubprocVecEnv`` worker died during training.  ``dead`` lists ``(label, pid, exitcode)``;
    ``timestep`` is the model's step count when it was noticed; ``checkpoint`` the last one saved
    (``None`` if none); ``resume_command`` the ``berry train`` command line that continues the run."""

    def __init__(self, message: str, dead: list, timestep: int, checkpoint: Path | None, resume_command: str):
        super().__init__(message)
        self.dead, self.timestep, self.checkpoint, self.resume_command = dead, timestep, checkpoint, resume_command


def load_config(path: str | Path) -> dict:
    """Read and check a training YAML; unknown keys are an error naming them."""
    cfg = check_config_keys(load_yaml(path), TRAIN_KEYS, REQUIRED, path)
    cfg.setdefault("env_kwargs", {})
    cfg.setdefault("n_envs", 2)
    cfg.setdefault("vec_env", "subproc")
    cfg.setdefault("eval_episodes", 20)
    cfg.setdefault("eval_freq", 10_000)
    cfg.setdefault("checkpoint_freq", 50_000)
    cfg.setdefault("residual", False)
    cfg.setdefault("residual_scale", 0.5)
    cfg.setdefault("residual_base", "controller")
    cfg.setdefault("residual_gate", "always")
    cfg.setdefault("residual_opening", False)
    cfg.setdefault("policy", "MlpPolicy")
    cfg.setdefault("policy_kwargs", {})
    cfg.setdefault("hyperparams", {})
    cfg.setdefault("out_dir", f"runs/{Path(path).stem}")
    cfg.setdefault("device", "cpu")
    cfg.setdefault("worker_poll_s", DEFAULT_POLL_S)
    for key in ("history", "value_warmup_steps"):
        value = cfg.get(key)
        if value is not None and not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            raise ValueError(f"{path}: {key} must be a whole number >= 0, got {value!r}")
    if cfg.get("init_from") is not None and cfg["algo"].lower() != "ppo":
        raise ValueError(f"{path}: init_from (a berry distill student) needs algo: ppo, got {cfg['algo']!r}")
    if cfg.get("init_log_std") is not None and not isinstance(cfg["init_log_std"], (int, float)):
        raise ValueError(f"{path}: init_log_std must be a number, got {cfg['init_log_std']!r}")
    from agents.inference.residual import RESIDUAL_BASES, check_gate

    if cfg["residual_base"] not in RESIDUAL_BASES:
        raise ValueError(f"{path}: residual_base must be one of {RESIDUAL_BASES}, got {cfg['residual_base']!r}")
    try:
        check_gate(cfg["residual_gate"], cfg["residual_base"])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if not isinstance(cfg["residual_opening"], bool):
        raise ValueError(f"{path}: residual_opening must be true or false, got {cfg['residual_opening']!r}")
    if cfg["vec_env"] not in ("subproc", "dummy"):
        raise ValueError(f"{path}: vec_env must be 'subproc' or 'dummy', got {cfg['vec_env']!r}")
    try:
        check_poll_s(cfg["worker_poll_s"])
    except ValueError as exc:
        raise ValueError(f"{path}: worker_poll_s: {exc}") from None
    return cfg


def make_env(env_id: str, env_kwargs: dict, residual: bool, residual_scale: float, history: int | None = None,
             residual_base: str = "controller", residual_gate: str = "always", residual_opening: bool = False):
    """One env, as a top-level function so that SubprocVecEnv workers can rebuild it; with
    ``residual``, seen through ``agents.inference.residual.ResidualWrapper`` on ``residual_base`` (with its
    ``residual_gate`` and ``residual_opening``); with
    ``history``, its last ``history`` observations flat (``agents.inference.history.HistoryPolicy``'s input)."""
    env = gym.make(env_id, **env_kwargs)
    if residual:
        from agents.inference.residual import ResidualWrapper

        env = ResidualWrapper(env, residual_scale, residual_base, residual_gate, residual_opening)
    if history:
        from gymnasium.wrappers import FlattenObservation, FrameStackObservation

        env = FlattenObservation(FrameStackObservation(env, int(history), padding_type="reset"))
    return env


def build_vec_env(cfg: dict, n_envs: int, seed: int, monitor_dir: Path | None, force_subproc: bool = False):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.training.vec_env import PollingSubprocVecEnv

    fn = functools.partial(make_env, cfg["env_id"], cfg["env_kwargs"], cfg["residual"], cfg["residual_scale"],
                           cfg.get("history"), cfg.get("residual_base", "controller"),
                           cfg.get("residual_gate", "always"), cfg.get("residual_opening", False))
    cls, kwargs = DummyVecEnv, None
    if cfg["vec_env"] == "subproc" and (n_envs > 1 or force_subproc):
        cls, kwargs = PollingSubprocVecEnv, {"poll_s": cfg.get("worker_poll_s", DEFAULT_POLL_S)}
    return make_vec_env(fn, n_envs=n_envs, seed=seed, vec_env_cls=cls, vec_env_kwargs=kwargs,
                        monitor_dir=str(monitor_dir) if monitor_dir else None,
                        monitor_kwargs={"info_keywords": ("is_success",)})


def _seeded_eval_callback(eval_seed: int, **kwargs):
    """SB3's EvalCallback, but every evaluation replays the same held-out episodes (seeds from
    ``eval_seed``): the stock one continues the eval env's RNG, so each evaluation sees other
    episodes and the best model is picked on noise as much as on skill."""
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(eval_seed)
            return super()._on_step()

    return SeededEvalCallback(**kwargs)


def _how_it_died(exitcode: int) -> str:
    if exitcode < 0:
        try:
            return f"killed by signal {-exitcode} ({signal.Signals(-exitcode).name})"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


def _dead_workers(vec_envs: dict, wait_s: float = 2.0) -> list:
    """``(label, pid, exitcode)`` of the dead workers of the ``SubprocVecEnv``s in ``vec_envs``
    (label -> vec env).  A worker whose pipe just broke may take a moment to be reaped, so this
    waits up to ``wait_s`` for one to exit if none has yet."""
    procs = [(label, i, p) for label, venv in vec_envs.items() for i, p in enumerate(getattr(venv, "processes", []))]
    if procs and all(p.exitcode is None for _, _, p in procs):
        multiprocessing.connection.wait([p.sentinel for _, _, p in procs], timeout=wait_s)
    return [(f"{label} {i} of {len(vec_envs[label].processes)}", p.pid, p.exitcode)
            for label, i, p in procs if p.exitcode is not None]


def _close_quietly(venv, timeout_s: float = 10.0) -> None:
    """Close a vec env that may have a dead worker: ``SubprocVecEnv.close`` would raise on the dead
    pipe (or wait forever on a stuck worker), so ask the live workers to close, then terminate and
    kill whatever is still running after ``timeout_s``."""
    procs = getattr(venv, "processes", None)
    if procs is None or getattr(venv, "closed", False):
        with contextlib.suppress(Exception):  # best effort: an error is already on its way
            venv.close()
        return
    for remote, proc in zip(venv.remotes, procs):
        if proc.is_alive():
            with contextlib.suppress(OSError, EOFError):
                remote.send(("close", None))
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        proc.join(max(deadline - time.monotonic(), 0.0))
    for proc in procs:
        for stop in (proc.terminate, proc.kill):
            if proc.is_alive():
                stop()
                proc.join(2.0)
    for remote in venv.remotes:
        with contextlib.suppress(OSError):
            remote.close()
    venv.closed = True


def _last_checkpoint(folder: Path, since: float) -> tuple[Path, int] | None:
    """The checkpoint with the most steps written into ``folder`` since ``since`` (a time.time())."""
    found = []
    for path in folder.glob("model_*_steps.zip"):
        try:
            steps = int(path.stem.split("_")[-2])
        except ValueError:
            continue
        if path.stat().st_mtime >= since:
            found.append((steps, path))
    if not found:
        return None
    steps, path = max(found)
    return path, steps


def _resume_command(config_path: str | Path, checkpoint: Path, remaining: int, out: Path) -> str:
    argv = ["berry", "train", "--config", str(config_path), "--resume", str(checkpoint),
            "--total-timesteps", str(remaining), "--out", str(out)]
    return shlex.join(argv)


def _worker_crashed(exc: BaseException, model, cfg: dict, envs: dict, out: Path, resume: str | None,
                    config_path: str | Path | None, start_steps: int, t0: float, pbar) -> WorkerCrashedError | None:
    """The WorkerCrashedError for ``exc`` if a worker of ``envs`` is dead (after closing them all and
    flushing the logs), else ``None``."""
    dead = _dead_workers(envs)
    if not dead:
        return None
    for venv in envs.values():
        _close_quietly(venv)
    if pbar is not None and getattr(pbar, "pbar", None) is not None:
        with contextlib.suppress(Exception):
            pbar.pbar.close()
    logger = getattr(model, "_logger", None)
    if logger is not None:
        with contextlib.suppress(Exception):
            logger.dump(model.num_timesteps)
        with contextlib.suppress(Exception):
            logger.close()
    steps = int(model.num_timesteps)
    target = start_steps + int(cfg["total_timesteps"])
    found = _last_checkpoint(out / "checkpoints", since=t0 - 1.0)
    if found is None and resume:
        found = (Path(resume), start_steps)
    deaths = "; ".join(f"{label} (pid {pid}) {_how_it_died(code)}" for label, pid, code in dead)
    lines = [(f"SubprocVecEnv worker died during training at about timestep {steps} of {target}: {deaths} "
              f"(SB3 saw {type(exc).__name__} on its pipe; a traceback from the worker itself, if any, is above)."),
             "The other workers were closed and the TensorBoard log flushed."]
    config_path = config_path or out / "config.yaml"
    if found is None:
        checkpoint, command = None, shlex.join(["berry", "train", "--config", str(config_path), "--out", str(out)])
        lines += [(f"No checkpoint was saved before the crash (checkpoint_freq is {cfg['checkpoint_freq']} steps); "
                   "start again with:"), f"  {command}"]
    else:
        checkpoint, ck_steps = found
        resumed_out = out.with_name(out.name + "-resumed")
        n = 2
        while resumed_out.exists():
            resumed_out, n = out.with_name(f"{out.name}-resumed{n}"), n + 1
        command = _resume_command(config_path, checkpoint, max(target - ck_steps, 1), resumed_out)
        lines += [f"Last checkpoint: {checkpoint} ({ck_steps} steps).",
                  f"Resume from it (to the same {target} steps in all) with:", f"  {command}"]
    return WorkerCrashedError("\n".join(lines), dead, steps, checkpoint, command)


def replay_buffer_path(checkpoint: str | Path) -> Path:
    """Where SB3's ``CheckpointCallback`` (``name_prefix="model"``) saves the replay buffer that goes
    with checkpoint ``model_<steps>_steps.zip``: ``model_replay_buffer_<steps>_steps.pkl`` beside it."""
    p = Path(checkpoint)
    return p.with_name(p.name.replace("model_", "model_replay_buffer_", 1)).with_suffix(".pkl")


def _load_replay_buffer(model, checkpoint: str) -> None:
    """Give an off-policy ``model`` resumed from ``checkpoint`` the replay buffer saved with it; without
    one (a best or final model, or a checkpoint from before buffers were saved) it resumes with an
    empty buffer, and says so."""
    if getattr(model, "replay_buffer", None) is None:
        return  # on-policy: nothing to load
    path = replay_buffer_path(checkpoint)
    if path.is_file():
        model.load_replay_buffer(path)
    else:
        print(f"berry train: no replay buffer beside {checkpoint} ({path.name}): resuming with an empty one",
              file=sys.stderr)


def train(cfg: dict, resume: str | None = None, progress_bar: bool = True, config_path: str | Path | None = None,
          callbacks: list | None = None) -> Path:
    """Train as the config says; returns the run folder.

    ``config_path`` (the YAML the config came from) is only used in the resume command that a
    :class:`WorkerCrashedError` gives (default: the run folder's ``config.yaml``); ``callbacks`` are
    extra SB3 callbacks, run after the checkpoint and evaluation ones."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, ProgressBarCallback

    # small MLPs: one thread is faster than two fighting the env workers for the 2 cores
    torch.set_num_threads(cfg.get("torch_threads", 1))
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=True))
    env = build_vec_env(cfg, cfg["n_envs"], cfg["seed"], out / "monitor")
    # the same VecEnv class as training (SB3's EvalCallback warns otherwise)
    eval_env = build_vec_env(cfg, 1, cfg["eval_seed"], None, force_subproc=cfg["n_envs"] > 1)
    algo = algorithm_class(cfg["algo"])
    if resume:
        model = algo.load(resume, env=env, device=cfg["device"], tensorboard_log=str(out / "tb"))
        _load_replay_buffer(model, resume)
    elif cfg.get("init_from"):
        model = _from_student(cfg, algo, env, out)
    else:
        model = algo(cfg["policy"], env, seed=cfg["seed"], verbose=0, device=cfg["device"],
                     tensorboard_log=str(out / "tb"), policy_kwargs=cfg["policy_kwargs"] or None,
                     **cfg["hyperparams"])
    if cfg.get("value_warmup_steps"):
        callbacks = [actor_frozen_callback(int(cfg["value_warmup_steps"])), *(callbacks or [])]
    per_env = max(cfg["n_envs"], 1)
    # the progress bar as SB3 adds it for progress_bar=True (last), but here so it can be closed after a crash
    pbar = ProgressBarCallback() if progress_bar else None
    callback_list = CallbackList([
        # off-policy algorithms (SAC, TD3, TQC) also save their replay buffer, which a resume loads
        CheckpointCallback(save_freq=max(cfg["checkpoint_freq"] // per_env, 1), save_path=str(out / "checkpoints"),
                           name_prefix="model", save_replay_buffer=True),
        _seeded_eval_callback(cfg["eval_seed"], eval_env=eval_env, n_eval_episodes=cfg["eval_episodes"],
                              eval_freq=max(cfg["eval_freq"] // per_env, 1), best_model_save_path=str(out / "best"),
                              log_path=str(out / "eval"), deterministic=True),
        *(callbacks or []),
        *([pbar] if pbar else []),
    ])
    start_steps = int(model.num_timesteps) if resume else 0
    t0 = time.time()
    try:
        model.learn(total_timesteps=cfg["total_timesteps"], callback=callback_list, progress_bar=False,
                    reset_num_timesteps=resume is None)
    except PIPE_ERRORS as exc:  # a worker's end of its pipe has gone
        crashed = _worker_crashed(exc, model, cfg, {"training worker": env, "evaluation worker": eval_env}, out,
                                  resume, config_path, start_steps, t0, pbar)
        if crashed is None:
            raise
        raise crashed from exc
    model.save(out / "model.zip")
    (out / "training.json").write_text(json.dumps({
        "env_steps": int(model.num_timesteps), "wall_time_s": time.time() - t0, "resumed_from": resume,
    }, indent=2))
    env.close()
    eval_env.close()
    return out


def _from_student(cfg: dict, algo, env, out: Path):
    """A PPO model on ``env`` with the policy network (and input standardisation) of the distilled
    student ``cfg["init_from"]``, its log standard deviation set to ``init_log_std`` if given."""
    import torch

    from agents.inference.algorithms import model_config

    if model_config(str(cfg["init_from"])).get("closing_head_file"):
        raise ValueError(f"init_from {cfg['init_from']}: the student has a closing head (agents.inference.closing_head), "
                         "which PPO's single network cannot hold; start from a student without one")
    student = algo.load(cfg["init_from"], device=cfg["device"])
    if student.observation_space != env.observation_space or student.action_space != env.action_space:
        raise ValueError(f"init_from {cfg['init_from']}: the student's spaces {student.observation_space}, "
                         f"{student.action_space} are not the env's {env.observation_space}, {env.action_space} "
                         f"(history {cfg.get('history')!r} and env_kwargs {cfg['env_kwargs']!r} must be the student's)")
    kwargs = dict(student.policy_kwargs)
    kwargs.update(cfg["policy_kwargs"] or {})
    model = algo(cfg["policy"], env, seed=cfg["seed"], verbose=0, device=cfg["device"],
                 tensorboard_log=str(out / "tb"), policy_kwargs=kwargs, **cfg["hyperparams"])
    state = student.policy.state_dict()
    actor = {k: v for k, v in state.items() if not k.startswith(("mlp_extractor.value_net", "value_net"))}
    missing, unexpected = model.policy.load_state_dict(actor, strict=False)
    if unexpected or any(not k.startswith(("mlp_extractor.value_net", "value_net")) for k in missing):
        raise ValueError(f"init_from {cfg['init_from']}: the student's policy does not fit the config's "
                         f"(missing {missing}, unexpected {unexpected})")
    if cfg.get("init_log_std") is not None:
        with torch.no_grad():
            model.policy.log_std.fill_(float(cfg["init_log_std"]))
    return model


def actor_frozen_callback(steps: int):
    """An SB3 callback that keeps a PPO policy's own weights (policy network, action head, log
    std) fixed until ``steps`` env steps are done: only the value network learns until then."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ActorFrozen(BaseCallback):
        def _set_trainable(self) -> None:
            policy, trainable = self.model.policy, self.model.num_timesteps >= steps
            for parameter in (*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(),
                              policy.log_std):
                parameter.requires_grad_(trainable)

        def _on_training_start(self) -> None:
            self._set_trainable()

        def _on_rollout_end(self) -> None:  # before the update that uses this rollout
            self._set_trainable()

        def _on_step(self) -> bool:
            return True

    return ActorFrozen()


def ship(run_dir: Path, dest: Path, which: str = "best") -> Path:
    """Copy a run's model (best or final) and its config into ``dest`` (a shipped policy)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    src = run_dir / "best" / "best_model.zip" if which == "best" else run_dir / "model.zip"
    shutil.copy(src, dest)
    shutil.copy(run_dir / "config.yaml", dest.with_suffix(".yaml"))
    return dest


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``berry train``'s flags, on ``parser`` (for an SB3 config and a ``backend: rllib`` one alike)."""
    parser.add_argument("--config", required=True, help="a training YAML (configs/train/*.yaml, configs/rllib/*.yaml)")
    parser.add_argument("--resume", default=None,
                        help="a checkpoint to continue from: a checkpoint zip (SB3), a checkpoint folder (RLlib)")
    parser.add_argument("--total-timesteps", type=positive_int, default=None, help="override the config's total_timesteps")
    parser.add_argument("--out", default=None, help="override the config's out_dir")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (RLlib: no line per iteration)")
    return parser


def run_command(args: argparse.Namespace) -> int:
    """``berry train`` with parsed ``args``: SB3 training, or RLlib's for a ``backend: rllib`` config."""
    from agents.training.rllib import is_rllib_config
    from agents.training.vec_env import WorkerEnvBuildError

    if is_rllib_config(args.config):  # backend: rllib (agents/training/rllib.py)
        from agents.training.rllib import run_command as rllib_command

        return rllib_command(args)
    cfg = with_overrides(load_config(args.config), total_timesteps=args.total_timesteps, out_dir=args.out)
    try:
        out = train(cfg, args.resume, progress_bar=not args.no_progress, config_path=args.config)
    except (WorkerCrashedError, WorkerEnvBuildError) as exc:
        print(f"berry train: error: {exc}", file=sys.stderr)
        return 1
    print(f"trained {cfg['algo']} on {cfg['env_id']}: {out / 'model.zip'}")
    return 0


def main(argv=None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="berry train", description=__doc__.split("\n\n")[0]))
    return run_command(parser.parse_args(argv))
