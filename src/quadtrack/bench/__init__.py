"""``quadtrack bench``: every controller over standard scenario ladders, with error bars and a
leaderboard (:func:`run_bench`, suites in ``benchsuites/``, format in :mod:`.suite`)."""

from quadtrack.bench.runner import BenchResult, run_bench
from quadtrack.bench.suite import BUILTIN_SUITES, BenchSuite, Rung, load_suite

__all__ = ["BUILTIN_SUITES", "BenchResult", "BenchSuite", "Rung", "load_suite", "run_bench"]
