"""What the paper's claims are judged on: the figures over named groups of runs
(:class:`Measure`), a claim and its verdict; the claims themselves are twin.experiments.claims'."""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass


class Unmeasured(Exception):
    """A claim needs runs (or a results field) these results do not have."""


def _mean(xs: list[float]) -> float:
    return statistics.fmean(xs) if xs else math.nan


class Measure:
    """Figures over the named groups; a missing or empty group makes the claim unmeasured."""

    def __init__(self, groups: dict[str, list[dict]]):
        self.g = groups

    def runs(self, name: str) -> list[dict]:
        if not self.g.get(name):
            raise Unmeasured(f"no runs of {name}")
        return self.g[name]

    def all_runs(self) -> list[dict]:
        return [r for rs in self.g.values() for r in rs]

    def blocks(self, name: str) -> float:
        return _mean([r["blocks_excavated"] for r in self.runs(name)])

    def power(self, name: str) -> float:
        return _mean([r["power_consumed_pct"] for r in self.runs(name)])

    def depleted(self, name: str) -> int:
        return sum(r["robots_depleted"] for r in self.runs(name))

    def dcs(self, subsystem: str) -> list[float]:
        """dc at detection of ``subsystem``, in the combination experiment with PFDDR (the
        paper's Fig. 4C)."""
        xs = [
            d["dc"]
            for r in self.runs("combined, PFDDR")
            for d in r["detections"]
            if d["subsystem"] == subsystem
        ]
        if not xs:
            raise Unmeasured(f"no {subsystem} detections")
        return xs


Judge = Callable[[Measure], tuple[bool, str]]


@dataclass(frozen=True)
class Claim:
    """One claim: a label, its tolerance as printed in the report, and its judge."""

    label: str
    tolerance: str
    judge: Judge


@dataclass(frozen=True)
class Verdict:
    """A claim judged: ``held`` is None when it is not measured."""

    label: str
    tolerance: str
    held: bool | None
    figure: str
