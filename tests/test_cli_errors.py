"""Every user error of every ``berry`` subcommand is one line on stderr that names the value, with
exit status 2 and no traceback: bad JSON, an unknown env id or version, an unknown policy, a
broken or foreign file, a bad value.  ``--debug`` (or ``BERRY_DEBUG=1``) shows the traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from berry_cli import cli

ROOT = Path(__file__).resolve().parents[1]
RESIDUAL_ZIP = ROOT / "tests" / "data" / "policies" / "ppo_dense_residual.zip"
PICK = "berry_env/PickIsolated-v0"


def _files(tmp_path: Path) -> dict[str, str]:
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(RESIDUAL_ZIP.read_bytes()[:1000])
    not_json = tmp_path / "not.json"
    not_json.write_text("hello\n")
    foreign_json = tmp_path / "foreign.json"
    foreign_json.write_text('{"rows": 3}\n')
    not_yaml = tmp_path / "not.yaml"
    not_yaml.write_text("a: [1, 2\n")
    unknown_key = tmp_path / "unknown_key.yaml"
    unknown_key.write_text(yaml.safe_dump({"algo": "ppo", "env_id": PICK, "total_timesteps": 10, "seed": 0,
                                           "eval_seed": 9, "learning_rat": 0.1}))
    distill_bad = tmp_path / "distill_bad.yaml"
    distill_bad.write_text(yaml.safe_dump({"env_id": PICK, "teacher": "oracle", "history": 0, "rounds": 1,
                                           "episodes_per_round": 1}))
    return {"truncated": str(truncated), "not_json": str(not_json), "foreign_json": str(foreign_json),
            "not_yaml": str(not_yaml), "unknown_key": str(unknown_key), "distill_bad": str(distill_bad),
            "missing": str(tmp_path / "no_such_file.yaml")}


CASES = [
    # (argv, a part of the one line that names the value)
    (["eval", "--policy", "baseline", "--env-kwargs", "{bad"], "'{bad'"),
    (["eval", "--policy", "baseline", "--env-kwargs", "[1, 2]"], "'[1, 2]'"),
    (["eval", "--policy", "baseline", "--env", "berry_env/PickDense-v9"], "`v9`"),
    (["eval", "--policy", "baseline", "--env", "berry_env/Nope-v0"], "`Nope`"),
    (["eval", "--policy", "nope", "--env", PICK], "'nope'"),
    (["eval", "--policy", "{truncated}", "--env", PICK, "--episodes", "1"], "truncated.zip"),
    (["eval", "--policy", "{not_json}", "--env", PICK, "--episodes", "1"], "not.json"),
    (["eval", "--policy", "baseline", "--env", PICK, "--episodes", "0"], "'0'"),
    (["eval", "--policy", "baseline", "--env", PICK, "--episodes", "1", "--env-kwargs", '{"neighbours": [9, 2]}'],
     "[9, 2]"),
    (["eval", "--policy", "baseline", "--env", PICK, "--episodes", "1", "--env-kwargs", '{"neighbour": 2}'],
     "neighbour"),
    (["eval", "--policy", "oracle", "--env", PICK, "--episodes", "1", "--policy-options", '{"bogus": 1}'], "bogus"),
    (["eval", "--policy", "baseline", "--env", PICK, "--paired-with", "{not_json}"], "not.json"),
    (["eval", "--policy", "baseline", "--env", PICK, "--paired-with", "{foreign_json}"], "foreign.json"),
    (["bench", "--check", "{not_json}"], "not.json"),
    (["bench", "--check", "{foreign_json}"], "foreign.json"),
    (["bench", "--check", "{missing}"], "no_such_file.yaml"),
    (["bench", "--policy", "nope", "--out", "{tmp}"], "'nope'"),
    (["bench", "--episodes", "-3"], "'-3'"),
    (["bench", "--env-kwargs", "[1]", "--out", "{tmp}"], "'[1]'"),
    (["robustness", "--policy", "nope", "--out", "{tmp}"], "'nope'"),
    (["robustness", "--axis", "colour", "--out", "{tmp}"], "'colour'"),
    (["robustness", "--episodes", "0"], "'0'"),
    (["robustness", "--add", "--policy", "baseline", "--out", "{tmp}/empty"], "--add"),
    (["eval", "--policy", "baseline", "--env", PICK, "--episodes", "1", "--env-kwargs", '{"camera_model": "perfect"}'],
     "'perfect'"),
    (["train", "--config", "{missing}"], "no_such_file.yaml"),
    (["train", "--config", "{not_yaml}"], "not.yaml"),
    (["train", "--config", "{unknown_key}"], "learning_rat"),
    (["train", "--config", "{unknown_key}", "--total-timesteps", "zero"], "'zero'"),
    (["distill", "--config", "{missing}"], "no_such_file.yaml"),
    (["distill", "--config", "{not_yaml}"], "not.yaml"),
    (["distill", "--config", "{distill_bad}"], "history"),
    (["record", "--out", "{tmp}/episode.png"], "episode.png"),
    (["record", "--env", "berry_env/Nope-v0", "--out", "{tmp}/e.gif"], "`Nope`"),
    (["record", "--policy", "nope", "--out", "{tmp}/e.gif"], "'nope'"),
    (["paper", "--episodes", "0"], "'0'"),
    (["demo", "--episodes-per-env", "0"], "'0'"),
    (["episodes", "--episodes", "none"], "'none'"),
    (["nosuch"], "'nosuch'"),
]


@pytest.mark.parametrize("argv,named", CASES, ids=[" ".join(a[:3]) + f" {n}" for a, n in CASES])
def test_a_user_error_is_one_line_with_status_2(argv, named, tmp_path, berry_user_error):
    files = {**_files(tmp_path), "tmp": str(tmp_path)}
    for key, value in files.items():
        argv = [a.replace("{" + key + "}", value) for a in argv]
    line = berry_user_error(argv)
    assert named in line, line


def test_debug_shows_the_traceback(monkeypatch):
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        cli.main(["--debug", "eval", "--policy", "nope", "--env", PICK])
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        cli.main(["eval", "--policy", "nope", "--env", PICK])
