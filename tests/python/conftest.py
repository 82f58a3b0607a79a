"""pytest options for the randomized suites.

    pytest                                   CI: every randomized check on --cases cases (default 300)
    pytest --cases 2000                      the same checks on more cases
    pytest --fuzz-examples 5000 -k fuzz      the parser fuzz tests with 5000 examples per target (make fuzz-long)
    pytest --runslow --cases 1000000         also the long runs (marked slow), --cases cases in all,
                                             chunked so memory stays small; the CI-sized checks keep
                                             their default count then, hypothesis draws 3000 examples

Seeds are fixed (COBOTSAFE_SEED overrides the base seed) and every failure message prints the seed
and case index together with a paste-able reproduction.
"""

from __future__ import annotations

import os
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

DEFAULT_CASES = 400          # per randomized check in the default run
DEFAULT_LONG_CASES = 100_000  # long runs when --runslow is given without --cases


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the long randomized tests (marked slow)")
    parser.addoption("--cases", type=int, default=None,
                     help=f"random cases: per check in the default run (default {DEFAULT_CASES}); "
                          f"with --runslow, in all for the long runs (default {DEFAULT_LONG_CASES})")
    parser.addoption("--fuzz-examples", type=int, default=None,
                     help="examples per target of the parser fuzz tests (test_fuzz_*.py; default: their own "
                          "bounded counts); the long run of `make fuzz-long`")


def pytest_configure(config):
    if config.getoption("--fuzz-examples") is not None:   # read by fuzzing.budget() when the modules load
        os.environ["COBOTSAFE_FUZZ_EXAMPLES"] = str(config.getoption("--fuzz-examples"))
    config.addinivalue_line("markers", "slow: long randomized runs (enable with --runslow)")
    # Hypothesis: deterministic (a failure reproduces on rerun), no deadline (a call takes
    # microseconds, but a busy CI machine can stall one); many more examples in long runs.
    examples = 3000 if config.getoption("--runslow") else 150
    settings.register_profile("cobotsafe", derandomize=True, deadline=None, max_examples=examples,
                              suppress_health_check=[HealthCheck.too_slow])
    settings.load_profile("cobotsafe")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="long randomized run: use --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def ci_cases(pytestconfig) -> int:
    """Cases for a randomized check that always runs."""
    given = pytestconfig.getoption("--cases")
    if given is None or pytestconfig.getoption("--runslow"):
        return DEFAULT_CASES
    return given


@pytest.fixture(scope="session")
def long_cases(pytestconfig) -> int:
    """Cases in all for a long (slow) run."""
    given = pytestconfig.getoption("--cases")
    return DEFAULT_LONG_CASES if given is None else given


@pytest.fixture(scope="session")
def base_seed() -> int:
    return int(os.environ.get("COBOTSAFE_SEED", "20200615"))


@pytest.fixture
def seed(base_seed, request) -> int:
    """A seed of its own for every test (and parameter set), stable across runs."""
    return base_seed ^ zlib.crc32(request.node.nodeid.encode())


@pytest.fixture
def rng(seed) -> np.random.Generator:
    return np.random.default_rng(seed)
