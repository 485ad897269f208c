"""ostlab.harness: check another implementation against the spec (spec/CONFORMANCE.md, R1801-R1899).

The implementation under test is a command speaking the ``ostlab-conform/2`` wire protocol on
its stdin and stdout.  :func:`run_suite` runs the versioned vector corpus against it at three
levels (schedule, run, agent) and judges every vector; ``ostlab serve`` is ostlab itself behind
the same protocol.
"""

from .runner import SuiteReport, VectorResult, run_suite
from .vectors import build_corpus, get_default_corpus_dir, load_corpus, write_corpus
from .wire import LEVELS, PROTOCOL

__all__ = ["PROTOCOL", "LEVELS", "run_suite", "SuiteReport", "VectorResult", "build_corpus", "write_corpus",
           "load_corpus", "get_default_corpus_dir"]
