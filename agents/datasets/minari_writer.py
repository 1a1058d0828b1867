"""Recorded episodes written as a Minari dataset through Minari's storage API, without jax.

Minari 0.5.4's ``DataCollector`` (and ``EpisodeBuffer.add_step_data``, which it calls every step)
imports jax, Minari's ``create`` extra.  The episodes here are recorded whole
(``agents.datasets.recording``), so they go to storage as whole arrays instead: a
``minari.dataset.minari_storage.MinariStorage`` made by ``MinariStorage.new`` in a folder of our
choosing, one ``EpisodeBuffer`` per episode built from its arrays (its constructor needs nothing
beyond Minari) and written by ``update_episodes``, each episode's metadata by
``update_episode_metadata`` and the dataset's by ``update_metadata``.  That needs ``minari`` and
``h5py`` only (and Pillow, which Minari's storage modules import).

The format is Minari's ``hdf5`` (the default of ``MinariStorage.new``): one ``main_data.hdf5`` with a
group per episode, arrays stored with their own dtype, episode metadata as the group's
attributes, beside Minari's ``metadata.json``.  JPEG encoding of image observations (Minari's
default) is off, so every array reads back bit for bit.

A dataset folder ``OUT`` holds the storage in ``OUT/data``, the layout of Minari's local datasets
(``MINARI_DATASETS_PATH/<dataset id>/data``): ``minari.MinariDataset("OUT/data")`` opens it, and so
does ``minari.load_dataset(OUT.name)`` with ``MINARI_DATASETS_PATH`` set to OUT's parent.  The
dataset id is OUT's name where it has Minari's form ``NAME-vN``, else that name made into one
(``NAME-v0``).

Minari is imported only inside these functions, so the rest of the project imports without it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

DATA_FORMAT = "hdf5"
"""Minari's storage format of the datasets written here."""
DATA_FOLDER = "data"
"""The folder, inside a dataset folder, that Minari's storage lives in."""
INSTALL_HINT = "pip install -e '.[datasets]' (or pip install 'minari==0.5.4' 'h5py>=3.8' pillow)"
"""How to install what writing and reading a dataset needs."""
EPISODE_RECORD_KEYS = ("episode_hash", "steps", "success", "damage_free_success", "shippable_success")
"""The fields of the evaluator's episode record kept as the episode's metadata (beside its seed)."""

_VERSIONED_ID = re.compile(r"^[-_\w]+-v\d+$")


def require_minari():
    """The ``minari`` module, with its HDF5 storage importable; ImportError saying what to install
    where it or h5py (or Pillow) is missing."""
    try:
        import h5py  # noqa: F401  (Minari's HDF5 storage)
        import minari
        import PIL.Image  # noqa: F401  (imported by Minari's storage modules)
    except ImportError as exc:
        raise ImportError(f"berry collect needs Minari's HDF5 storage ({exc}): {INSTALL_HINT}") from exc
    return minari


def dataset_id_for(folder: Path) -> str:
    """The Minari dataset id of a dataset written to ``folder``: its name where that has Minari's
    form ``NAME-vN``, else the name with each character Minari does not take replaced by ``_``,
    and ``-v0`` appended."""
    name = Path(folder).name
    if _VERSIONED_ID.match(name):
        return name
    return (re.sub(r"[^-_\w]", "_", name) or "dataset") + "-v0"


def stored_action_space(action_space):
    """The action space of the stored actions: ``action_space``'s box as float64, the dtype the env
    acts in (``agents.datasets.recording``'s actions are the policy's, as float64, clipped to it)."""
    from gymnasium import spaces

    return spaces.Box(action_space.low.astype(np.float64), action_space.high.astype(np.float64),
                      dtype=np.float64)


class MinariWriter:
    """A new Minari dataset (HDF5 storage) in ``data_path``, a folder that does not exist yet or is
    empty, for episodes of the env whose spaces and ``EnvSpec`` are given; ``metadata`` (JSON-able
    values) is added to the dataset's with ``dataset_id`` and Minari's version.  :meth:`add`
    appends one recorded episode."""

    def __init__(self, data_path: Path, dataset_id: str, observation_space, action_space, env_spec,
                 metadata: dict) -> None:
        minari = require_minari()
        from minari.dataset.minari_storage import MinariStorage

        data_path = Path(data_path).absolute()  # Minari's get_size doubles a relative path
        self.storage = MinariStorage.new(data_path, observation_space=observation_space,
                                         action_space=stored_action_space(action_space), env_spec=env_spec,
                                         data_format=DATA_FORMAT, jpeg_encoding=False)
        self.storage.update_metadata({"dataset_id": dataset_id, "minari_version": minari.__version__, **metadata})
        self.episodes = 0

    def add(self, episode: dict) -> None:
        """Write ``episode`` (``agents.datasets.recording.record_chunk``'s: arrays, ``infos``,
        ``seed`` and the evaluator's ``record``) as the next episode: its arrays and infos, its
        seed, and the fields of :data:`EPISODE_RECORD_KEYS` as its metadata."""
        from minari.data_collector.episode_buffer import EpisodeBuffer

        buffer = EpisodeBuffer(
            seed=int(episode["seed"]), observations=episode["observations"], actions=episode["actions"],
            rewards=episode["rewards"], terminations=episode["terminations"], truncations=episode["truncations"],
            infos=episode["infos"],
        )
        self.storage.update_episodes([buffer])
        record = episode["record"]
        self.storage.update_episode_metadata([{k: record[k] for k in EPISODE_RECORD_KEYS}], [self.episodes])
        self.episodes += 1


__all__ = ["DATA_FOLDER", "DATA_FORMAT", "EPISODE_RECORD_KEYS", "INSTALL_HINT", "MinariWriter", "dataset_id_for",
           "require_minari", "stored_action_space"]
