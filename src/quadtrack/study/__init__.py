"""Studies: the paper's reproduction and the options study."""

from quadtrack.study.common import StudyResult, run_study
from quadtrack.study.paper_values import PAPER_TABLE3, PAPER_TABLE4, paper_metrics
from quadtrack.study.reproduce import reproduce

__all__ = ["PAPER_TABLE3", "PAPER_TABLE4", "StudyResult", "paper_metrics", "reproduce", "run_study"]
