"""Shared pieces of the parser fuzz tests (tests/python/test_fuzz_*.py, docs/fuzzing.md).

- budget(n): the Hypothesis settings of one target: n examples in the default run, the long run's count with
  `pytest --fuzz-examples N` (or COBOTSAFE_FUZZ_EXAMPLES=N; `make fuzz-long`). Derandomized (the profile of
  conftest.py): the same examples on every run, so a failure reproduces.
- mutated(seeds): a structure-blind byte mutator over valid seed files/messages (bit flips, bytes set,
  truncation, deletions, insertions, chunks duplicated, 4/8-byte words set to extreme values at aligned
  offsets: where CDR, MCAP and sqlite keep their lengths and counts).
- no_hang(seconds): turns a parser that does not return into a test failure (SIGALRM; a BaseException, so
  that a parser's `except Exception` cannot swallow it).
- outcome(): the Hypothesis event that records what each example ended in (--hypothesis-show-statistics).
"""

from __future__ import annotations

import contextlib
import os
import signal
import struct
from typing import Sequence

from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st

ENV = "COBOTSAFE_FUZZ_EXAMPLES"


def long_examples() -> int:
    """Examples per target of the long run (0: the default, bounded run)."""
    try:
        return max(0, int(os.environ.get(ENV, "0")))
    except ValueError:
        return 0


def budget(default: int, **kwargs) -> settings:
    """Settings of one fuzz target: `default` examples (the long run's count when one is asked for)."""
    n = long_examples() or default
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much],
                    **kwargs)


class Hang(BaseException):
    """A parser that did not return within its time limit."""


@contextlib.contextmanager
def no_hang(seconds: float = 30.0):
    """Fail (Hang) when the block runs longer than `seconds` (generous: 2 shared cores, a loaded machine)."""
    def alarm(signum, frame):
        raise Hang(f"did not return within {seconds:g} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def outcome(label: str) -> None:
    event(label)


# 32/64-bit words a length, count or offset field is set to
EXTREME_U32 = (0, 1, 2, 3, 4, 7, 8, 15, 16, 0x7F, 0x80, 0xFF, 0x100, 0xFFFF, 0x10000, 0x7FFFFFFF, 0x80000000,
               0xFFFFFFFE, 0xFFFFFFFF)
EXTREME_U64 = (0, 1, 0x7FFFFFFF, 0xFFFFFFFF, 0x100000000, 0x7FFFFFFFFFFFFFFF, 0x8000000000000000,
               0xFFFFFFFFFFFFFFFF)
EXTREME_F64 = (float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 5e-324, 0.0, -0.0)
_OPS = ("flip", "byte", "truncate", "delete", "insert", "duplicate", "u32", "u64", "f64", "zero")


@st.composite
def mutated(draw, seeds: Sequence[bytes], max_ops: int = 4, ops: Sequence[str] = _OPS) -> bytes:
    """One of `seeds` with 1..max_ops byte-level mutations."""
    data = bytearray(draw(st.sampled_from(list(seeds))))
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(list(ops)))
        n = len(data)
        pos = draw(st.integers(0, max(n - 1, 0)))
        if op in ("u32", "u64", "f64") and draw(st.booleans()):
            pos -= pos % (4 if op == "u32" else 8)
        if op == "flip" and n:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "byte" and n:
            data[pos] = draw(st.integers(0, 255))
        elif op == "truncate":
            del data[pos:]
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 64))]
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=32))
        elif op == "duplicate" and n:
            end = min(n, pos + draw(st.integers(1, 64)))
            at = draw(st.integers(0, n))
            data[at:at] = data[pos:end]
        elif op == "u32":
            data[pos:pos + 4] = struct.pack("<I", draw(st.sampled_from(EXTREME_U32)))
        elif op == "u64":
            data[pos:pos + 8] = struct.pack("<Q", draw(st.sampled_from(EXTREME_U64)))
        elif op == "f64":
            data[pos:pos + 8] = struct.pack("<d", draw(st.sampled_from(EXTREME_F64)))
        elif op == "zero":
            k = draw(st.integers(1, 64))
            data[pos:pos + k] = bytes(len(data[pos:pos + k]))
    return bytes(data)


@st.composite
def mutated_lines(draw, seeds: Sequence[str], max_ops: int = 3, values: Sequence[str] = ()) -> str:
    """One of the text `seeds` with 1..max_ops line-level mutations: lines deleted, duplicated, swapped, cut,
    a value (after '=' or ' ') replaced by one of `values` or by an extreme number."""
    lines = draw(st.sampled_from(list(seeds))).split("\n")
    extremes = list(values) + ["0", "-1", "1e308", "-1e308", "nan", "inf", "-inf", "99999999999999999999999",
                               "-9223372036854775809", "18446744073709551616", '""', "[]", "{}", "true", "1.5",
                               '"\\u0000"', '"~nosuchuser/x"', "1979-05-27T07:32:00Z"]
    for _ in range(draw(st.integers(1, max_ops))):
        if not lines:
            break
        op = draw(st.sampled_from(("delete", "duplicate", "swap", "cut", "value", "value", "value")))
        i = draw(st.integers(0, len(lines) - 1))
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(draw(st.integers(0, len(lines))), lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "cut":
            lines[i] = lines[i][:draw(st.integers(0, len(lines[i])))]
        else:
            line = lines[i]
            sep = "=" if "=" in line else " "
            if sep in line:
                head = line.split(sep, 1)[0]
                lines[i] = f"{head}{sep} {draw(st.sampled_from(extremes))}" if sep == "=" else \
                    f"{head}{sep}{draw(st.sampled_from(extremes))}"
    return "\n".join(lines)
