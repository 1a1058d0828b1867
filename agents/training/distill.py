"""``berry distill``: a privileged teacher distilled into a student that sees only what the robot
senses, by DAgger (Ross, Gordon & Bagnell 2011), on stable-baselines3 policies.

The teacher is a registered policy that may read the simulator (``oracle``: it keeps per-episode
flags, which it updates from the world at every call, so asked at every step of the student's
own episode its labels follow the student's trajectory).  The student is an SB3 ``PPO`` actor
(``MlpPolicy``) whose input is the last ``history`` observations of the config's env (default
plus camera stream with ``obs_mode: camera``), oldest first, the first one repeated before there
are enough (``agents.inference.history.HistoryPolicy``, which ``berry eval`` wraps around it; Gymnasium's
``FrameStackObservation(env, history, padding_type="reset")`` then ``FlattenObservation`` give
the same vectors, for RL fine-tuning).  DAgger round ``i``:

1. run ``episodes_per_round`` training episodes (seeds ``seed + i x episodes_per_round`` ...,
   in the envs of ``train_env_ids`` in turn: by default ``env_id`` alone, the held-out env), each
   step taking the teacher's action with probability ``beta_i = beta0 x beta_decay ^ i``
   (a draw from the run's seeded generator) and the student's otherwise, the teacher's motion
   commands with noise of std ``teacher_noise`` if set (:func:`collect`); label every step's
   student input with the teacher's action;
2. add them to the data of all rounds (after round 0, with ``standardise: true``, the default,
   the student's inputs are standardised by that round's mean and spread per input, fixed from
   then on: ``agents.inference.standardise``) and fit the student's deterministic action (the Gaussian's
   mean) to the labels, ``epochs`` passes, Adam: the motion and servo commands by mean squared
   error, the cut command as the decision it is, by a logistic loss on its margin over the cut
   threshold (the student cuts when its command exceeds the threshold, as the env does); with
   ``close_margin`` set, the servo labels that shut the fingers (-1) are fitted as
   ``-1 - close_margin`` (the env clips the command, so it shuts them alike), on every step or,
   with ``close_margin_steps: closing``, only where the teacher was closing on the target.  The
   teacher cuts on one step of an episode in a hundred or so; those steps' loss is weighted by
   ``cut_weight`` (``balanced``: the ratio of steps without a cut to steps with one, so both
   count alike; without it the fitted command never reaches the threshold);
3. save the student (``round_<i>/model.zip``), evaluate it on ``eval_episodes`` held-out episodes
   (seeds ``eval_seed`` ...) through ``agents.evaluation.evaluator`` as ``berry eval`` would, log its
   damage-free and shippable rates and loss to TensorBoard (``tb/``) and ``progress.csv``, and keep
   the best by shippable rate (damage-free with the target's stem in spec) as ``best/model.zip``.

``closing_head: true`` gives the student a second network, fitted each round to the teacher's
closing flag by a logistic loss, that sets the opening command to -1 wherever it says the teacher
would be closing on the target (``agents.inference.closing_head``, fitted by ``agents.training.closing_head``: closing is a decision the teacher takes
once and keeps, which a mean squared error on mixed labels turns into a part-open hold).
``student_init: PATH.zip`` starts from a trained student (its input settings must be this
config's; its own standardisation is kept) with no data, and ``fit_student: false`` keeps its
weights as they are, so that a run can fit only the head on the states that student visits.
``handover: paper`` (default ``none``) is saved with each round's model: loaded, evaluated held
out and benchmarked, the student then hands over to the paper's alignment and cut once its IR
sensors see the berry swallowed (``agents.inference.handover``); its DAgger episodes are the network's own.

``dataset: DIR`` takes round 0's data from a dataset that ``berry collect`` recorded (its first
``episodes_per_round`` episodes) instead of live episodes: each episode's observations stacked into
the student's inputs as a live episode's are, its recorded actions as the labels and its
``infos["teacher_closing"]`` as the closing flags (``agents.training.recorded``).  The dataset must
be of ``teacher`` with its default options (``berry collect`` records a policy so), recorded on one
of ``train_env_ids`` with this config's ``env_kwargs``, on seeds apart from the held-out ones, and
round 0 is then all the teacher's (``beta0: 1``); it draws nothing from the run's generator.  Later
rounds run live, as without it.

``--resume RUN_DIR`` goes on from the last finished round (its data, student and generator state).
``continue_from: RUN_DIR`` in a config starts a new run from another run's last finished round in
the same way (its data, student and generator state are read, the other run is left as it is), so
a later stage may change what the first fixed (``train_env_ids``, ``rounds``, ``epochs``, ...):
its rounds count on from there, and it must see the same input (``env_kwargs``, ``history``,
``net_arch``, ``standardise``).  Every seed and setting is in the YAML, saved beside each model as
``config.yaml``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import berry_env  # noqa: F401  (registers the ids)
from agents.arguments import positive_int
from agents.evaluation.perturbations import randomisation
from agents.inference.algorithms import model_config
from agents.inference.closing_head import HEAD_FILE
from agents.inference.handover import check_handover
from agents.inference.history import HistoryPolicy, stacked_space
from agents.training.closing_head import fit_closing_head, new_closing_head
from agents.training.config import check_config_keys, with_overrides
from agents.training.fitting import SpacesOnly, cut_weight_of, fit, label_of
from berry_env.config import load_yaml
from berry_env.tasks.base import MOTION_COMMANDS

DISTILL_KEYS = {"env_id", "env_kwargs", "teacher", "teacher_options", "history", "net_arch", "seed", "eval_seed", "eval_episodes",
                "rounds", "episodes_per_round", "beta0", "beta_decay", "epochs", "batch_size", "learning_rate",
                "eval_workers", "cut_weight", "close_margin", "close_margin_steps", "standardise", "teacher_noise", "train_env_ids", "continue_from",
                "student_init", "fit_student", "closing_head", "handover", "randomise", "dataset", "out_dir"}
REQUIRED = {"env_id", "teacher", "history", "rounds", "episodes_per_round"}


def load_config(path: str | Path) -> dict:
    """Read and check a distillation YAML (unknown or missing keys are an error naming them)."""
    cfg = check_config_keys(load_yaml(path), DISTILL_KEYS, REQUIRED, path)
    cfg.setdefault("env_kwargs", {})
    cfg.setdefault("teacher_options", {})
    cfg.setdefault("net_arch", [256, 256])
    cfg.setdefault("seed", 1000)
    cfg.setdefault("eval_seed", 900_000)
    cfg.setdefault("eval_episodes", 50)
    cfg.setdefault("beta0", 1.0)
    cfg.setdefault("beta_decay", 0.5)
    cfg.setdefault("epochs", 10)
    cfg.setdefault("batch_size", 512)
    cfg.setdefault("learning_rate", 1e-3)
    cfg.setdefault("eval_workers", 2)
    cfg.setdefault("cut_weight", "balanced")
    cfg.setdefault("close_margin", 0.0)
    cfg.setdefault("close_margin_steps", "all")
    cfg.setdefault("standardise", True)
    cfg.setdefault("teacher_noise", 0.0)
    cfg.setdefault("student_init", None)
    cfg.setdefault("fit_student", True)
    cfg.setdefault("closing_head", False)
    cfg.setdefault("handover", "none")
    cfg.setdefault("randomise", "none")
    cfg.setdefault("dataset", None)
    if cfg["randomise"] not in RANDOMISATIONS:
        raise ValueError(f"{path}: randomise must be one of {list(RANDOMISATIONS)}, got {cfg['randomise']!r}")
    cfg.setdefault("out_dir", f"runs/{Path(path).stem}")
    cfg.setdefault("train_env_ids", [cfg["env_id"]])
    ids = cfg["train_env_ids"]
    if not (isinstance(ids, list) and ids and all(isinstance(e, str) for e in ids)):
        raise ValueError(f"{path}: train_env_ids must be a non-empty list of env ids, got {ids!r}")
    unknown = [e for e in ids if e not in gym.registry]
    if unknown:
        raise ValueError(f"{path}: train_env_ids {unknown} are not registered env ids")
    for key in ("history", "rounds", "episodes_per_round", "epochs", "batch_size", "eval_episodes", "eval_workers"):
        if not (isinstance(cfg[key], int) and not isinstance(cfg[key], bool) and cfg[key] >= 1):
            raise ValueError(f"{path}: {key} must be a whole number >= 1, got {cfg[key]!r}")
    weight = cfg["cut_weight"]
    if not (weight == "balanced" or (isinstance(weight, (int, float)) and not isinstance(weight, bool) and weight > 0)):
        raise ValueError(f"{path}: cut_weight must be 'balanced' or a number > 0, got {weight!r}")
    margin = cfg["close_margin"]
    if not (isinstance(margin, (int, float)) and not isinstance(margin, bool) and margin >= 0.0):
        raise ValueError(f"{path}: close_margin must be a number >= 0, got {margin!r}")
    if cfg["close_margin_steps"] not in CLOSE_MARGIN_STEPS:
        raise ValueError(f"{path}: close_margin_steps must be one of {sorted(CLOSE_MARGIN_STEPS)}, "
                         f"got {cfg['close_margin_steps']!r}")
    check_handover(cfg["handover"], str(path))
    noise = cfg["teacher_noise"]
    if not (isinstance(noise, (int, float)) and not isinstance(noise, bool) and 0.0 <= noise <= 1.0):
        raise ValueError(f"{path}: teacher_noise must lie in [0, 1], got {noise!r}")
    for key in ("standardise", "fit_student", "closing_head"):
        if not isinstance(cfg[key], bool):
            raise ValueError(f"{path}: {key} must be true or false, got {cfg[key]!r}")
    for key in ("beta0", "beta_decay"):
        if not (isinstance(cfg[key], (int, float)) and 0.0 <= cfg[key] <= 1.0):
            raise ValueError(f"{path}: {key} must lie in [0, 1], got {cfg[key]!r}")
    if cfg.get("continue_from") is not None:
        _check_continued_run(cfg, path)
    if cfg["student_init"] is not None:
        if cfg.get("continue_from") is not None:
            raise ValueError(f"{path}: student_init and continue_from both name a student to start from; give one")
        _check_student_init(cfg, path)
    if cfg["dataset"] is not None:
        _check_dataset(cfg, path)
    if not cfg["fit_student"] and cfg["student_init"] is None and cfg.get("continue_from") is None:
        raise ValueError(f"{path}: fit_student: false keeps the student as it starts, so it needs a trained one "
                         "(student_init or continue_from)")
    return cfg


RANDOMISATIONS = ("none", "suite")
"""``randomise``: ``none`` (every training episode nominal) or ``suite`` (each training episode's
``reset`` options drawn by ``agents.evaluation.perturbations.randomisation``: every per-episode
axis of the perturbation suite between nominal and its realistic end; the held-out evaluation
stays nominal)."""

CLOSE_MARGIN_STEPS = {"all", "closing"}
"""Where ``close_margin`` moves the servo's shut labels: on every step, or only on the steps where
the teacher is closing on the target (its ``closing()``), not while its closed tips
approach the stop below the berry."""

CONTINUE_KEYS = ("env_kwargs", "history", "net_arch", "standardise")
"""The settings a run started by ``continue_from`` shares with the run it goes on from."""


def _check_continued_run(cfg: dict, path) -> None:
    """ValueError, naming the folder or the setting, unless ``continue_from`` is a finished
    distillation run whose input settings (``CONTINUE_KEYS``) are this config's."""
    run = Path(cfg["continue_from"])
    if not (run / "state.json").is_file() or not (run / "config.yaml").is_file():
        raise ValueError(f"{path}: continue_from {str(run)!r} is not a distillation run with a finished round "
                         "(no state.json and config.yaml there)")
    _check_same_inputs(cfg, yaml.safe_load((run / "config.yaml").read_text()), f"run in continue_from {str(run)!r}",
                       path)


def _check_same_inputs(cfg: dict, before: dict, what: str, path) -> None:
    """ValueError, naming the setting, unless ``before`` (the saved config of ``what``) has this
    config's input settings (``CONTINUE_KEYS``)."""
    for key in CONTINUE_KEYS:
        if before.get(key) != cfg[key]:
            raise ValueError(f"{path}: {key} = {cfg[key]!r} differs from {before.get(key)!r}, the value of the {what}")


def _check_dataset(cfg: dict, path) -> None:
    """ValueError, naming the setting, unless ``dataset`` can be round 0 of this config: a dataset
    (``recorded.check_dataset``: on one of ``train_env_ids``, with ``env_kwargs``, at least
    ``episodes_per_round`` episodes) of ``teacher`` with its default options, on seeds apart from
    the held-out ``eval_seed`` ones, in a run that starts at round 0 with ``beta0`` 1."""
    from agents.training.recorded import check_dataset

    if not isinstance(cfg["dataset"], str):
        raise ValueError(f"{path}: dataset must be the folder of a berry collect dataset, got {cfg['dataset']!r}")
    meta = check_dataset(cfg["dataset"], cfg["train_env_ids"], cfg["env_kwargs"], cfg["episodes_per_round"], str(path))
    if meta.get("policy") != cfg["teacher"]:
        raise ValueError(f"{path}: dataset {cfg['dataset']!r} holds episodes of {meta.get('policy')!r}, the teacher "
                         f"is {cfg['teacher']!r}: its actions are the labels only where they are the teacher's")
    if cfg["teacher_options"]:
        raise ValueError(f"{path}: dataset {cfg['dataset']!r} holds {cfg['teacher']!r} with its default options "
                         f"(berry collect records a policy so); teacher_options {cfg['teacher_options']!r} would "
                         "label the later rounds with another teacher")
    if cfg["beta0"] != 1.0:
        raise ValueError(f"{path}: round 0 from a dataset is all the teacher's actions (beta 1); beta0 must be 1, "
                         f"got {cfg['beta0']!r}")
    if cfg.get("continue_from") is not None:
        raise ValueError(f"{path}: dataset gives round 0's data and continue_from starts after round 0; give one")
    first = int(meta.get("seed", 0))
    last = first + cfg["episodes_per_round"] - 1
    held_first, held_last = cfg["eval_seed"], cfg["eval_seed"] + cfg["eval_episodes"] - 1
    if meta.get("env_id") == cfg["env_id"] and first <= held_last and held_first <= last:
        raise ValueError(f"{path}: dataset {cfg['dataset']!r} seeds {first}..{last} overlap the held-out seeds "
                         f"{held_first}..{held_last} (eval_seed)")


def _check_student_init(cfg: dict, path) -> None:
    """ValueError, naming the file or the setting, unless ``student_init`` is a student model zip of
    ``berry distill`` whose input settings (``CONTINUE_KEYS``) are this config's."""
    init = str(cfg["student_init"])
    if not Path(init).is_file():
        raise ValueError(f"{path}: student_init {init!r} is not a file")
    before = model_config(init)
    if not before.get("history"):
        raise ValueError(f"{path}: student_init {init!r} has no distillation config beside it (no history)")
    _check_same_inputs(cfg, before, f"student in student_init {init!r}", path)


def _new_student(cfg: dict, env) -> "PPO":  # noqa: F821
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    # an SB3 model needs an env of the student's spaces only to be built: a stand-in with them
    space = stacked_space(env.observation_space, cfg["history"])
    action_space = env.action_space
    venv = make_vec_env(lambda: SpacesOnly(space, action_space), n_envs=1)
    policy_kwargs = {"net_arch": list(cfg["net_arch"])}
    if cfg.get("standardise", True):
        from agents.inference.standardise import StandardisingExtractor

        policy_kwargs["features_extractor_class"] = StandardisingExtractor
    model = PPO("MlpPolicy", venv, seed=cfg["seed"], device="cpu", verbose=0, learning_rate=cfg["learning_rate"],
                policy_kwargs=policy_kwargs)
    return model


def collect(env, teacher, student: HistoryPolicy, seeds: list[int], beta: float, rng: np.random.Generator,
            bar=None, teacher_noise: float = 0.0, randomise: str = "none") -> tuple[np.ndarray, np.ndarray, dict]:
    """DAgger's data from episodes of ``seeds``: (student inputs, teacher actions, stats).  ``env``
    and ``teacher`` are one env and its teacher, or equal-length lists of envs and their teachers,
    the episode of ``seeds[k]`` then run in the ``k mod n``-th (scenes taken in turn).  Each step
    the executed action is the teacher's with probability ``beta``, else the student's; an executed
    teacher action's motion commands get Gaussian noise of std ``teacher_noise`` (clipped to the
    action space; DART, Laskey et al. 2017: the teacher's own episodes then visit the states around
    its path, where its labels say how to get back); the label is the teacher's action itself.
    ``stats["teacher_closing"]`` says for each step whether the teacher was closing on the target
    then (its ``closing()``; False for a teacher without it).  ``randomise="suite"``: each
    episode's reset options are drawn from ``rng`` first (``perturbations.randomisation``)."""
    inputs, labels, closing = [], [], []
    wins = steps = 0
    envs, teachers = (env, teacher) if isinstance(env, (list, tuple)) else ([env], [teacher])
    if len(envs) != len(teachers):
        raise ValueError(f"collect: {len(envs)} envs but {len(teachers)} teachers")
    for k, s in enumerate(seeds):
        env, teacher = envs[k % len(envs)], teachers[k % len(envs)]
        options = randomisation(rng) if randomise == "suite" else None
        obs, _ = env.reset(seed=s, options=options)
        if hasattr(teacher, "reset"):
            teacher.reset(0)
        student.reset()
        while True:
            x = student.stack(obs)
            label, _ = teacher.predict(obs, deterministic=True)
            label = label_of(label)
            inputs.append(x)
            labels.append(label)
            closing.append(bool(teacher.closing()) if hasattr(teacher, "closing") else False)
            if rng.random() < beta:
                action = label
                if teacher_noise > 0.0:
                    action = label.copy()
                    action[MOTION_COMMANDS] = np.clip(action[MOTION_COMMANDS] + rng.normal(0.0, teacher_noise, 3), -1.0, 1.0)
            else:
                action = student.act(x)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                wins += bool(info["is_success"])
                break
        if bar is not None:
            bar.update(1)
    return np.array(inputs), np.array(labels), {"episodes": len(seeds), "steps": steps, "success": wins / len(seeds),
                                                "teacher_closing": np.array(closing, dtype=bool)}


def save_student(model, cfg: dict, folder: Path, head=None) -> Path:
    """``folder/model.zip`` with ``config.yaml`` beside it (what ``berry eval --policy`` reads: the
    algorithm, the env kwargs and the history) and the closing head, if any, as
    ``folder/closing_head.zip`` (the saved config's ``closing_head_file`` then names that file)."""
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    meta = {**cfg, "algo": "ppo", "residual": False, "student_of": cfg["teacher"]}
    if head is not None:
        head.save(folder / HEAD_FILE)
        meta["closing_head_file"] = HEAD_FILE
    (folder / "config.yaml").write_text(yaml.safe_dump(meta, sort_keys=True))
    return folder / "model.zip"


def distill(cfg: dict, resume: str | Path | None = None, progress_bar: bool = True, log=print) -> Path:
    """Run the config's DAgger rounds (from the last finished one of ``resume``, a run folder);
    returns the run folder."""
    import torch
    from stable_baselines3 import PPO
    from torch.utils.tensorboard import SummaryWriter

    from agents.evaluation.evaluator import evaluate
    from agents.inference.registry import make_policy

    torch.set_num_threads(1)
    torch.manual_seed(cfg["seed"])
    out = Path(resume or cfg["out_dir"])
    state_file = out / "state.json"
    resuming = resume is not None and state_file.is_file()
    continuing = not resuming and cfg.get("continue_from") is not None
    start = out if resuming else Path(cfg["continue_from"]) if continuing else None  # the run to go on from
    state = json.loads((start / "state.json").read_text()) if start is not None else None
    if continuing and state["round"] + 1 >= cfg["rounds"]:
        raise ValueError(f"rounds = {cfg['rounds']} leaves nothing to run after round {state['round']} of the run "
                         f"in continue_from {str(start)!r}: rounds count on from there")
    if (start is not None and cfg.get("close_margin") and cfg.get("close_margin_steps") == "closing"
            and "teacher_closing" not in np.load(start / "data.npz").files):
        raise ValueError(f"close_margin_steps: closing needs the teacher's closing flags, which the data of "
                         f"{str(start)!r} does not hold (a run made before they were recorded)")
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=True))
    train_ids = cfg.get("train_env_ids") or [cfg["env_id"]]
    envs = [gym.make(env_id, **cfg["env_kwargs"]) for env_id in train_ids]
    teachers = [make_policy(cfg["teacher"], e, **dict(cfg["teacher_options"])) for e in envs]
    env = envs[0]
    if start is not None:
        model = PPO.load(start / f"round_{state['round']}" / "model.zip", device="cpu")
        data = np.load(start / "data.npz")
        inputs, labels = list(data["inputs"]), list(data["labels"])
        closing = list(data["teacher_closing"]) if "teacher_closing" in data else [False] * len(labels)
        rng = np.random.default_rng()
        rng.bit_generator.state = state["rng"]
        first = state["round"] + 1
        best = -1.0 if continuing else state["best"]  # a continued run keeps the best of its own rounds
        log(f"{'continuing' if continuing else 'resuming'} {start} after round {state['round']}: "
            f"{len(inputs)} labelled steps")
    else:
        model = PPO.load(cfg["student_init"], device="cpu") if cfg.get("student_init") else _new_student(cfg, env)
        inputs, labels, closing = [], [], []
        rng = np.random.default_rng(cfg["seed"])
        first, best = 0, -1.0
    saved_head = start / f"round_{state['round']}" / HEAD_FILE if start is not None else None
    head = (PPO.load(saved_head, device="cpu") if cfg.get("closing_head") and saved_head is not None
            and saved_head.is_file() else None)  # else made once the first round's statistics are set
    for loaded in (model, head):  # a loaded model's optimizer keeps its own step size
        if loaded is not None:
            for group in loaded.policy.optimizer.param_groups:
                group["lr"] = cfg["learning_rate"]
    student = HistoryPolicy(model, cfg["history"], head)
    writer = SummaryWriter(str(out / "tb"))
    new_log = not (out / "progress.csv").exists()
    bar = None
    if progress_bar:
        from tqdm import tqdm

        bar = tqdm(total=(cfg["rounds"] - first) * cfg["episodes_per_round"], unit="episode", desc="distill")
    try:
        with open(out / "progress.csv", "a", newline="", encoding="utf-8") as fh:
            table = csv.writer(fh)
            if new_log:
                table.writerow(["round", "beta", "labelled_steps", "rollout_success", "loss", "closing_head_loss",
                                "eval_damage_free", "wall_s", "eval_shippable"])
            for i in range(first, cfg["rounds"]):
                t0 = time.time()
                beta = cfg["beta0"] * cfg["beta_decay"] ** i
                n = cfg["episodes_per_round"]
                seeds = list(range(cfg["seed"] + i * n, cfg["seed"] + (i + 1) * n))
                if i == 0 and cfg.get("dataset"):  # the recorded episodes of the teacher instead of live ones
                    from agents.training.recorded import dataset_round

                    x, y, stats = dataset_round(cfg["dataset"], cfg["history"], n, bar)
                else:
                    x, y, stats = collect(envs, teachers, student, seeds, beta, rng, bar, cfg["teacher_noise"],
                                          cfg.get("randomise", "none"))
                inputs.extend(x)
                labels.extend(y)
                closing.extend(stats["teacher_closing"])
                data_x, data_y, data_closing = np.array(inputs), np.array(labels), np.array(closing, dtype=bool)
                if i == 0 and cfg["standardise"] and not cfg.get("student_init"):
                    # the input statistics of the teacher's own episodes, then fixed (a student_init keeps its own)
                    from agents.inference.standardise import set_statistics

                    set_statistics(model.policy.features_extractor, data_x)
                loss = float("nan")
                if cfg.get("fit_student", True):
                    loss = fit(model, data_x, data_y, cfg["epochs"], cfg["batch_size"], rng,
                               cut_weight_of(data_y, cfg["cut_weight"]), cfg.get("close_margin", 0.0),
                               data_closing if cfg.get("close_margin_steps") == "closing" else None)
                head_loss = float("nan")
                if cfg.get("closing_head"):
                    if head is None:  # the student's input statistics copied, as they now are
                        head = new_closing_head(model, cfg["net_arch"], cfg["seed"], cfg["learning_rate"])
                    head_loss = fit_closing_head(head, data_x, data_closing, cfg["epochs"], cfg["batch_size"], rng)
                    student.closing_head = head
                path = save_student(model, cfg, out / f"round_{i}", head)
                result = evaluate(str(path), cfg["env_id"], cfg["eval_episodes"], cfg["eval_seed"],
                                  cfg["eval_workers"], dict(cfg["env_kwargs"]))
                rate, shippable = result["damage_free_success_rate"], result["shippable_success_rate"]
                if shippable > best:  # the best round by shippable picks (damage-free, the stem in spec)
                    best = shippable
                    save_student(model, cfg, out / "best", head)
                np.savez_compressed(out / "data.npz", inputs=data_x, labels=data_y, teacher_closing=data_closing)
                state_file.write_text(json.dumps({"round": i, "best": best, "rng": rng.bit_generator.state}))
                wall = time.time() - t0
                table.writerow([i, beta, len(inputs), stats["success"], loss, head_loss, rate, round(wall, 1), shippable])
                fh.flush()
                for key, value in (("beta", beta), ("labelled_steps", len(inputs)), ("rollout_success", stats["success"]),
                                   ("loss", loss), ("closing_head_loss", head_loss), ("eval_damage_free", rate),
                                   ("eval_shippable", shippable)):
                    writer.add_scalar(f"distill/{key}", value, i)
                writer.flush()
                log(f"round {i}: beta {beta:.3f}, {len(inputs)} labelled steps, rollouts {stats['success']:.0%}, "
                    f"loss {loss:.4f}{f', closing head loss {head_loss:.4f}' if head is not None else ''}, "
                    f"held-out damage-free {rate:.1%}, shippable {shippable:.1%} ({wall:.0f} s)")
    finally:
        if bar is not None:
            bar.close()
        writer.close()
        for e in envs:
            e.close()
    save_student(model, cfg, out, head)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``berry distill``'s flags, on ``parser``."""
    parser.add_argument("--config", required=True, help="a distillation YAML (configs/distill/*.yaml)")
    parser.add_argument("--resume", default=None, metavar="RUN_DIR", help="go on from this run's last finished round")
    parser.add_argument("--rounds", type=positive_int, default=None, help="override the config's rounds")
    parser.add_argument("--out", default=None, help="override the config's out_dir")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def run_command(args: argparse.Namespace) -> int:
    """``berry distill`` with parsed ``args``."""
    cfg = with_overrides(load_config(args.config), rounds=args.rounds, out_dir=args.out)
    out = distill(cfg, resume=args.resume, progress_bar=not args.no_progress)
    print(f"student: {out / 'model.zip'} (best on the held-out episodes: {out / 'best' / 'model.zip'})")
    return 0


def main(argv=None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="berry distill", description=__doc__.split("\n\n")[0]))
    return run_command(parser.parse_args(argv))


__all__ = ["DISTILL_KEYS", "add_arguments", "collect", "distill", "load_config", "main", "run_command", "save_student"]
