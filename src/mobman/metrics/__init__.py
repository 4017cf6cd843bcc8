"""Judging a run: scalar metrics (:mod:`.performance`), the tracking error (:mod:`.errors`),
the verdict (:mod:`.verdict`) and comparisons of runs (:mod:`.compare`).

The face re-exports the metrics, as ``mobman.metrics`` always did; import the verdict and the
comparison from their modules.
"""
from mobman.metrics.errors import error_norm as error_norm
from mobman.metrics.performance import (MAX_AFTER_TIMES as MAX_AFTER_TIMES, compute_metrics as compute_metrics,
                                        error_summary as error_summary, settling_time as settling_time,
                                        slip_metrics as slip_metrics, write_metrics as write_metrics)

__all__ = ["compute_metrics", "slip_metrics", "write_metrics", "settling_time", "error_norm", "error_summary",
           "MAX_AFTER_TIMES"]
