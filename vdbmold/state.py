"""The design state: one object that flows through the stages.

Each stage reads what earlier stages produced and adds its own results under new names; it
never replaces or edits an earlier result. `Design.add` enforces the first rule, and arrays are
frozen (read-only) when they are added, which enforces the second. The runner may free a
result that no later stage and no output reads (`Design.free`, to save memory; memory.py); reading
it afterwards is an error that says so. One that only the outputs read may be packed
(`Design.pack`, memory.Packed): it is read with np.asarray then.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from vdbmold.memory import Packed


class Design:
    """Results of the stages run so far, plus parameters, timings and notes."""

    def __init__(self, params: dict):
        object.__setattr__(self, "_fields", {})
        object.__setattr__(self, "params", dict(params))
        object.__setattr__(self, "timings", {})
        object.__setattr__(self, "notes", [])
        object.__setattr__(self, "_freed", {})

    def add(self, **fields: object) -> None:
        """Add results; a name that already exists is an error (stages never overwrite)."""
        for name, value in fields.items():
            if name in self._fields:
                raise AttributeError(f"design already has '{name}'; stages add results, never replace them")
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            self._fields[name] = value

    def free(self, *names: str, why: str = "") -> None:
        """Drop results to save memory: `name` drops a whole result, `name.attr` one array of a
        dataclass result (the rest of it stays). Names not present are ignored."""
        for name in names:
            base, _, attr = name.partition(".")
            if base not in self._fields:
                continue
            if attr:
                value = self._fields[base]
                if getattr(value, attr, None) is None:
                    continue
                self._fields[base] = dataclasses.replace(value, **{attr: None})
            else:
                del self._fields[base]
            self._freed[name] = why

    def pack(self, *names: str) -> None:
        """Keep results that the later stages read once or not at all (only the outputs do) in a
        fraction of their bytes (memory.Packed; an array, a tuple of arrays, or `name.attr` one
        array of a dataclass result): reading one then gives a Packed, which np.asarray makes an
        array again. Names not present are ignored."""
        for name in names:
            base, _, attr = name.partition(".")
            if base not in self._fields:
                continue
            value = self._fields[base]
            if attr:
                if getattr(value, attr, None) is None:
                    continue
                self._fields[base] = dataclasses.replace(value, **{attr: Packed.of(getattr(value, attr))})
            else:
                self._fields[base] = Packed.of(value)

    def has(self, name: str) -> bool:
        return name in self._fields

    def __getattr__(self, name):
        fields = object.__getattribute__(self, "_fields")
        if name in fields:
            return fields[name]
        freed = object.__getattribute__(self, "_freed")
        if name in freed:
            raise AttributeError(f"design freed '{name}' {freed[name]}".rstrip() + " to save memory")
        raise AttributeError(f"design has no '{name}' yet (which stage makes it?)")

    def __setattr__(self, name, value):
        raise AttributeError("use Design.add(name=value); results are never reassigned")

    @contextmanager
    def timed(self, stage: str) -> Iterator[None]:
        """Record the wall time of a stage under `stage`."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[stage] = round(time.perf_counter() - t0, 4)

    def names(self) -> list[str]:
        return list(self._fields)
