import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "tests"))


@pytest.fixture(scope="session")
def ctx():
    import turb
    return turb.Context()


@pytest.fixture(scope="module")
def p():
    """The fig10 preset, fresh per module (a module that needs another scene defines its own `p`)."""
    import turb
    return turb.preset("fig10")
