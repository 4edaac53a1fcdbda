"""Thin typer commands, one per pipeline stage; all logic lives in ``pipeline``."""

import time

#: when the stage command started (package import, before torch and the pipeline are imported): every
#: metrics file records ``stage_seconds`` from here, the table `promptmono show-metrics --timings` prints
STARTED = time.perf_counter()
