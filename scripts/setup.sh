#!/usr/bin/env bash
# One-step set-up on a fresh machine: a virtual environment in .venv with
# berry_env and everything the demo, training and tests need.
#
# torch: the CPU wheel is installed first (TORCH_SPEC, default torch==2.13.0),
# so the "torch" requirement of the [train] extra is already met and pip does
# not fetch a multi-GB CUDA build.  A GPU user sets, e.g.,
#   TORCH_SPEC="torch" TORCH_INDEX_URL=https://download.pytorch.org/whl/cu124 bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
VENV="${VENV:-.venv}"
TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}"
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
if ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
    if [ -n "${TORCH_INDEX_URL:-}" ]; then
        "${PIP[@]}" install "$TORCH_SPEC" --index-url "$TORCH_INDEX_URL"
    else
        "${PIP[@]}" install "$TORCH_SPEC"
    fi
fi
# constraints.txt pins what an episode's bits depend on (NumPy, PyBullet, Gymnasium, SB3) to the
# versions of the golden hashes and the committed results; CONSTRAINTS="" installs the newest instead
CONSTRAINTS="${CONSTRAINTS-constraints.txt}"
"${PIP[@]}" install ${CONSTRAINTS:+-c "$CONSTRAINTS"} -e ".[train,test,render,zoo,bench,ray,datasets,offline]"
# the offline extra's d3rlpy 2.8.0 brings gym 0.26.2, whose import prints a notice that gym is
# unmaintained to stderr (on some of berry's error paths too, which are then no longer one line)
# where gym-notices is installed; gym itself runs without it (its import tries the notice and
# goes on), so it is removed: `pip check` then names gym-notices as missing
"${PIP[@]}" uninstall -y gym-notices
# robomimic 0.3.0, for the test that reads `berry export`'s HDF5 back with robomimic's own
# SequenceDataset: without its dependencies, because PyPI's torchvision 0.28.0 is a CUDA build that
# does not load on the CPU torch (docs/datasets.md).  The two modules the reader needs
# (robomimic.utils.dataset, robomimic.utils.obs_utils) import only torch, h5py, numpy, tqdm and
# termcolor; `pip check` names the two left out (egl-probe, torchvision)
"${PIP[@]}" install --no-deps robomimic==0.3.0 "termcolor>=2"
