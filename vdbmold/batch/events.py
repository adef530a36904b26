"""What a batch hears as its models start and finish: a progress line each (stderr, none when
quiet), and each result recorded in OUT/batch.json at once, so that a batch stopped half-way is
resumed from what it had finished.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import TextIO

from vdbmold.batch.models import write_record
from vdbmold.batch.summary import now


class Events:
    """Progress lines (on `stream`, stderr by default; none when quiet) and the record, as the
    models of `jobs` ({model: job}) start and finish; `results` holds each model's result."""

    def __init__(self, out: Path, record: dict, jobs: dict, quiet: bool, stream: TextIO | None = None):
        self.out, self.record, self.jobs, self.quiet = out, record, jobs, quiet
        self.stream = stream or sys.stderr
        self.results = {}
        self.lock = threading.Lock()
        self.n_started = 0
        self.seen = set()
        self.total = len(jobs)
        self.width = max((len(m) for m in jobs), default=5)

    def say(self, text: str) -> None:
        """One progress line."""
        if not self.quiet:
            with self.lock:
                self.stream.write(text + "\n")
                self.stream.flush()

    def started(self, model: str, where: str) -> None:
        """`model` started in `where` (a process, a host); again when its pool broke while it ran."""
        with self.lock:
            again = model in self.seen
            self.seen.add(model)
            self.n_started += not again
            n = self.n_started
        if again:
            self.say(f"  again   {model:<{self.width}}  (alone: a process of the pool died while it ran; {where})")
        else:
            self.say(f"  start   {model:<{self.width}}  ({n}/{self.total}, {where})")

    def finished(self, res: dict) -> None:
        """A model's result (run_model's dict): kept, recorded in OUT/batch.json, and said."""
        model = res["model"]
        job = self.jobs[model]
        self.results[model] = res
        entry = {
            "input": job["fingerprint"],
            "parameters": job["parameters"],
            "finished": now(),
            **{k: res.get(k) for k in ("status", "code", "error", "seconds", "peak_memory_mb", "host")},
        }
        with self.lock:
            self.record["models"][model] = entry
            write_record(self.out, self.record)
        mb = f"{res['peak_memory_mb']:6.0f} MB" if res.get("peak_memory_mb") is not None else "     - MB"
        s = f"{res['seconds']:7.1f} s" if res.get("seconds") is not None else "      - s"
        tail = f"  {res.get('release_check') or ''}" if res["status"] == "ok" else f"  {res['error']}"
        self.say(f"  {'ok' if res['status'] == 'ok' else 'FAILED':<7} {model:<{self.width}}  {s} {mb}{tail}")
