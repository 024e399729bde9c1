import pathlib
import warnings

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = pathlib.Path(__file__).resolve().parent / "data"


@pytest.fixture(autouse=True)
def _quiet_checkers():
    # Constant observation entries (p_BS, p_m^end) have equal bounds on purpose; the env
    # checkers warn about it.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*maximum and minimum values are equal.*")
        warnings.filterwarnings("ignore", message=".*not having a spec.*")
        yield
