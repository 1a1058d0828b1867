"""Measuring policies: the evaluator (seeded episodes in this process, worker processes or Ray
tasks), episode records and hashes, statistics, the paired comparison of two runs, the bench.

It knows a policy only by its name, resolved by ``agents.inference.registry``, and by SB3's
``predict``.  The names most callers need are here::

    from agents.evaluation import evaluate, paired_comparison
"""

from agents.evaluation.episodes import EvaluationJob, run_chunk, run_episode, split_seeds
from agents.evaluation.evaluator import evaluate, summarise
from agents.evaluation.report import format_paired, markdown_table, paired_comparison, write_json

__all__ = ["EvaluationJob", "evaluate", "format_paired", "markdown_table", "paired_comparison", "run_chunk",
           "run_episode", "split_seeds", "summarise", "write_json"]
