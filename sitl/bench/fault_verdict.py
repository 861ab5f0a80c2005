"""``bench faults``' verdict per cell: as its fault expects, or not."""

from __future__ import annotations

import enum


class Verdict(enum.Enum):
    """A cell's verdict: as the fault expects (``expected``), or not."""

    PASS = "pass"
    FAIL = "FAIL"
    FAIL_EXPECTED = "FAIL (expected)"
    PASS_UNEXPECTED = "pass (UNEXPECTED: must fail)"

    @property
    def expected(self) -> bool:
        return self in (Verdict.PASS, Verdict.FAIL_EXPECTED)


def verdict(fault, found: list[str]) -> Verdict:
    """``fault`` (a :class:`~beesight.sitl.bench.faults.Fault`) and what went wrong."""
    if fault.expect_fail:
        return Verdict.FAIL_EXPECTED if found else Verdict.PASS_UNEXPECTED
    return Verdict.FAIL if found else Verdict.PASS
