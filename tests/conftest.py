"""Shared test configuration.

pytest puts this folder on ``sys.path`` (rootdir-relative "prepend" import mode), so the
helper modules beside the tests (``c_harness``, ``codegen_points``) import by name.

``pytest --update-golden`` rewrites the committed ``generated/`` folders from their specs
instead of failing on a stale one (SymForce's update switch).
"""

from __future__ import annotations

import pytest
from hypothesis import settings

# No per-example deadline for any property test: a loaded machine makes one flaky (hypothesis'
# default is 200 ms), and a test never asserts a wall time. A test's own @settings still applies.
settings.register_profile("synth", deadline=None)
settings.load_profile("synth")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite generated/ from specs/ instead of failing when it is stale")


@pytest.fixture
def update_golden(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture(autouse=True)
def _sigint_handler_restored():
    """Every test starts with Python's own Ctrl-C handler: a test that leaves SIGINT ignored would
    make every later subprocess start with it ignored (the interrupt tests then see no signal)."""
    import signal
    yield
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        signal.signal(signal.SIGINT, signal.default_int_handler)
