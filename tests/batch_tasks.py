"""Tasks for tests/test_batch.py that a batch's worker processes import by name: the real
run_model, but a model named "crash" ends its process at once (as a segfault or the OOM killer
would), and the others wait a little first, so that they are running when it dies."""

import os
import time

from vdbmold.batch.task import run_model
from vdbmold.io.atomic import atomic_folder


def crash_or_delay(job):
    if job["model"] == "crash":
        os._exit(7)
    time.sleep(1.5)
    return run_model(job)


def hang_or_design(job):
    """A model named "hang" starts writing its design folder (the temporary folder beside OUT that
    io.atomic.atomic_folder makes) and then never finishes; the others are designed."""
    if job["model"] == "hang":
        with atomic_folder(job["out"], True) as tmp:
            (tmp / "design.json").write_text("{}")
            time.sleep(600)
    return run_model(job)
