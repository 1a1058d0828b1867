"""A reduced soak of benchmarks/soak.py (the full one is 10,000 resets and 100,000 steps) and
a make-and-close loop, both watching this process's RSS.  About 25 s on 2 cores."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SOAK_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"

SOAK_RESETS = 1500
SOAK_STEPS = 6000
SOAK_WARMUP_RESETS = 300
SOAK_BOUND_MB = 8.0
"""[MB] the most the RSS may rise over the 1,200 resets and 4,800 steps after the warm-up (the
full soak's bound is ``soak.RSS_GROWTH_BOUND_MB``, 20 MB over 9,500 resets); the steady growth
must also stay under ``soak.RSS_RATE_BOUND_MB_PER_1000`` (1 MB per 1000 resets).  Measured: under
0.1 MB, with the slope under 0.01 MB per 1000 resets."""

CLOSE_ENVS = 30
CLOSE_BOUND_MB = 12.0
"""[MB] the most the RSS may rise over making, resetting, stepping and closing 30 envs (after 5
warm-up ones): 400 kB an env.  An env that is not freed keeps its physics server, about 33 MB;
pybullet itself keeps about 17 kB of every mesh shape made with ``vertices=`` (and references to
the vertex lists) after its client disconnects, which is about 175 kB a PickDense env (measured
5 MB for 30), so the bound is not zero."""


@pytest.fixture(scope="module")
def soak():
    spec = importlib.util.spec_from_file_location("berry_soak_benchmark", SOAK_PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.mark.slow
def test_soak_rss_stays_flat(soak):
    result = soak.run_soak("berry_env/PickDense-v0", resets=SOAK_RESETS, steps=SOAK_STEPS,
                           warmup_resets=SOAK_WARMUP_RESETS, sample_every=500, seed=1)
    assert result["resets"] >= SOAK_RESETS
    assert result["steps"] == SOAK_STEPS
    assert result["cuts"] > 0  # some steps ran the cut sequence
    growth = result["growth"]
    assert growth["resets_after_baseline"] >= SOAK_RESETS - SOAK_WARMUP_RESETS
    passed, reasons = soak.verdict(growth, bound_mb=SOAK_BOUND_MB)
    rss = [round(s["rss_mb"], 2) for s in result["samples"]]
    assert passed, (f"{reasons}; RSS samples [MB]: {rss}; pybullet bodies {result.get('bodies_at_warmup')} at the "
                    f"warm-up end, {result.get('bodies_at_end')} at the end")


@pytest.mark.slow
def test_closed_envs_free_their_memory(soak):
    result = soak.close_cycle("berry_env/PickDense-v0", envs=CLOSE_ENVS, warmup=5)
    assert result["all_disconnected"], "a closed env's pybullet client is still connected"
    assert result["checked"] == CLOSE_ENVS + 5
    assert result["peak_growth_mb"] <= CLOSE_BOUND_MB, (
        f"RSS rose {result['peak_growth_mb']:.1f} MB over {CLOSE_ENVS} closed envs (bound {CLOSE_BOUND_MB} MB): "
        f"{[round(x, 1) for x in result['rss_mb']]}"
    )


def test_a_short_soak_and_close_cycle_run(soak):
    """The smallest case of both: 3 resets and 200 steps, 2 envs made and closed."""
    result = soak.run_soak("berry_env/PickDense-v0", resets=3, steps=200, warmup_resets=1, sample_every=50, seed=1)
    assert result["steps"] == 200 and result["resets"] >= 3
    closed = soak.close_cycle("berry_env/PickDense-v0", envs=2, warmup=1)
    assert closed["all_disconnected"]
