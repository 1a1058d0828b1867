"""Recorded episodes as datasets: ``berry collect`` runs a registered policy's seeded episodes and
writes them as a Minari dataset (``minari`` and ``h5py``, the ``datasets`` extra; imported only
when a dataset is written or read).

* ``agents.datasets.recording``: one episode's observations, actions, rewards, flags, privileged
  state and the oracle's closing decision, recorded as the evaluator runs it;
* ``agents.datasets.minari_writer``: those episodes written through Minari's storage API;
* ``agents.datasets.staging``: the output folder written whole or not at all;
* ``agents.datasets.provenance``: the project's version, git commit and pinned versions;
* ``agents.datasets.reading``: a dataset's folder, metadata, episodes and outcome counts
  (``berry datasets``);
* ``agents.datasets.export_robomimic``: a dataset in robomimic's HDF5 layout (``berry export``);
* ``agents.datasets.collect``: ``berry collect`` itself::

    from agents.datasets import collect_dataset

    collect_dataset("oracle", "berry_env/PickDense-v0", episodes=10, seed=0, out="datasets/oracle-v0")
"""

from agents.datasets.collect import collect_dataset

__all__ = ["collect_dataset"]
