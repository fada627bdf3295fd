"""Case catalogue against the thesis's printed ECI states (Tables 4.1, 5.1)."""
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance.cases import CASES, get_case

DATA = Path(__file__).resolve().parent / "data"      # vendored thesis tables (tests/data/README.md)


def _rows(name):
    path = DATA / name
    lines = [l for l in path.read_text().splitlines() if l and not l.startswith("#")]
    return [l.split(",") for l in lines[1:]]


@pytest.mark.parametrize("table,prefix,col", [("baldwin_table_4_1.csv", "circular", 4),
                                              ("baldwin_table_5_1.csv", "elliptic", 5)])
def test_states_match_printed_tables(table, prefix, col):
    rows = _rows(table)
    assert len(rows) == (28 if prefix == "circular" else 30)
    for f in rows:
        r, v = CASES[f"{prefix}-{f[0]}"].state()
        r_tab = np.array(f[col:col + 3], float) * 1e3
        v_tab = np.array(f[col + 3:col + 6], float) * 1e3
        # printed to 1 m and 1 mm/s·1000 (3 decimals in km, km/s), truncated
        assert np.all(np.abs(r - r_tab) < 1.01)
        assert np.all(np.abs(v - v_tab) < 1.01)


def test_unknown_case_is_clear():
    with pytest.raises(ValueError, match="unknown case"):
        get_case("circular-99")
