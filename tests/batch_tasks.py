"""Tasks for tests/test_batch.py that a batch's worker processes import by name: the real
run_model, but a model named "crash" ends its process at once (as a segfault or the OOM killer
would), and the others wait a little first, so that they are running when it dies."""

import os
import time

from vdbmold import batch


def crash_or_delay(job):
    if job["model"] == "crash":
        os._exit(7)
    time.sleep(1.5)
    return batch.run_model(job)
