"""``berry export`` (agents/datasets/export_robomimic.py): a recorded dataset in robomimic's HDF5
layout holds the dataset's episodes bit for bit (checked with h5py against the documented layout),
robomimic's own ``SequenceDataset`` reads it where robomimic is installed, and bad input is one
line."""

from __future__ import annotations

import json

import numpy as np
import pytest

ENV = "berry_env/PickIsolated-v0"
CAMERAS = {"obs_mode": "cameras"}
PARTS = ("state", "camera", "container_camera")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The oracle's episodes of seeds 50-52 on PickIsolated-v0 (cameras mode) as a dataset and its
    robomimic export: (the dataset folder, the HDF5 file)."""
    pytest.importorskip("minari")
    from agents.datasets.collect import collect_dataset
    from berry_cli import cli

    root = tmp_path_factory.mktemp("export")
    dataset = collect_dataset("oracle", ENV, 3, 50, root / "oracle-v0", env_kwargs=CAMERAS)
    out = root / "oracle.hdf5"
    assert cli.main(["export", str(dataset), "--out", str(out)]) == 0
    return dataset, out


def test_the_export_holds_the_episodes_in_robomimics_layout(exported):
    import h5py

    from agents.datasets.reading import episode_metadata, open_dataset

    dataset, out = exported
    source = open_dataset(dataset)
    episodes, metas = list(source.iterate_episodes()), episode_metadata(source)
    with h5py.File(out, "r") as fh:
        data = fh["data"]
        assert sorted(data.keys()) == ["demo_0", "demo_1", "demo_2"]
        assert data.attrs["total"] == sum(len(e) for e in episodes)
        assert json.loads(data.attrs["env_args"]) == {"env_name": ENV, "type": 2, "env_kwargs": CAMERAS}
        assert json.loads(data.attrs["berry_metadata"])["command"] == source.storage.metadata["command"]
        assert json.loads(data.attrs["observation_parts"]) == list(PARTS)
        for k, (episode, meta) in enumerate(zip(episodes, metas)):
            demo = data[f"demo_{k}"]
            n = len(episode)
            assert demo.attrs["num_samples"] == n and demo.attrs["seed"] == meta["seed"] == 50 + k
            assert demo.attrs["episode_hash"] == meta["episode_hash"]
            assert bool(demo.attrs["shippable_success"]) == meta["shippable_success"]
            assert list(demo["obs"].keys()) == sorted([*PARTS, "privileged"])
            joined = np.concatenate([demo["obs"][p][()] for p in PARTS], axis=1)
            joined_next = np.concatenate([demo["next_obs"][p][()] for p in PARTS], axis=1)
            assert joined.dtype == np.float32 and [demo["obs"][p].shape[1] for p in PARTS] == [13, 6, 6]
            assert np.array_equal(joined, episode.observations[:-1])
            assert np.array_equal(joined_next, episode.observations[1:])
            assert np.array_equal(demo["obs"]["privileged"][()], episode.infos["privileged"][:-1])
            assert np.array_equal(demo["actions"][()], episode.actions)
            assert np.array_equal(demo["rewards"][()], episode.rewards)
            assert np.array_equal(demo["dones"][()].astype(bool), episode.terminations)
            assert np.array_equal(demo["teacher_closing"][()].astype(bool), episode.infos["teacher_closing"])
        for key, outcome in (("success", "success"), ("damage_free", "damage_free_success"),
                             ("shippable", "shippable_success")):
            names = [name.decode() for name in fh["mask"][key][()]]
            assert names == [f"demo_{k}" for k, m in enumerate(metas) if m[outcome]], key


def test_robomimics_sequence_dataset_reads_the_export(exported):
    sequence = pytest.importorskip("robomimic.utils.dataset")
    obs_utils = pytest.importorskip("robomimic.utils.obs_utils")
    import h5py

    _, out = exported
    keys = [*PARTS, "privileged"]
    obs_utils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": keys}})
    reader = sequence.SequenceDataset(hdf5_path=str(out), obs_keys=keys, dataset_keys=("actions", "rewards", "dones"),
                                      hdf5_use_swmr=False, load_next_obs=True)
    with h5py.File(out, "r") as fh:
        total = int(fh["data"].attrs["total"])
        first = fh["data/demo_0"]
        assert len(reader) == total
        item = reader[3]  # step 3 of demo 0
        for key in keys:
            assert np.array_equal(item["obs"][key][0], first["obs"][key][3].astype(np.float32)), key
            assert np.array_equal(item["next_obs"][key][0], first["next_obs"][key][3].astype(np.float32)), key
        assert np.array_equal(item["actions"][0], first["actions"][3].astype(np.float32))
        kept = sequence.SequenceDataset(hdf5_path=str(out), obs_keys=keys, dataset_keys=("actions",),
                                        hdf5_use_swmr=False, filter_by_attribute="shippable")
        assert len(kept) == sum(int(fh[f"data/{name.decode()}"].attrs["num_samples"])
                                for name in fh["mask/shippable"][()])


def test_an_existing_output_is_one_line_and_left_alone(exported, capsys):
    from berry_cli import cli

    dataset, out = exported
    before = out.read_bytes()
    assert cli.main(["export", str(dataset), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("berry export: error: ") and "exists" in err and len(err.splitlines()) == 1
    assert out.read_bytes() == before
    assert cli.main(["export", str(out.parent / "nowhere"), "--out", str(out.parent / "x.hdf5")]) == 2
    assert "is not a berry collect dataset" in capsys.readouterr().err
    assert not (out.parent / "x.hdf5").exists()
