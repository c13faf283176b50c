"""labkit.params carries the paper's numbers, with units and sources, read-only."""

import math

import pytest

from labkit import params


# (name, value, unit) as the paper states them: §3.1, eq. (1), §3.2, Fig. 4, §4.2, §2.2
PAPER = [
    ("T1", 0.028, "s", "§3.1"),
    ("ALTER_DELAY", 0.0375, "s", "§3.1"),
    ("ARM_RISE_TIME", 0.027, "s", "§3.1"),
    ("TAU1", 0.003, "s", "eq. (1)"),
    ("TAU2", 0.005, "s", "eq. (1)"),
    ("N_MIN", 3, "1", "§3.2"),
    ("N_MAX", 9, "1", "§3.2"),
    ("N_EXPERIMENT", 5, "1", "§3.2"),
    ("VISION_DELAY_PERIODS", 1, "T2", "§3.2"),
    ("K_BEST", 0.05, "1", "§4.2"),
    ("POLE_PLACEMENT_POLE", 0.1, "1", "§4.2"),
    ("POLE_PLACEMENT_MULTIPLICITY", 5, "1", "§4.2"),
    ("GRID_ROWS", 5, "1", "§2.2"),
    ("GRID_SPOTS", 25, "1", "§2.2"),
]


@pytest.mark.parametrize("name, value, unit, section", PAPER)
def test_constant_has_paper_value_unit_and_source(name, value, unit, section):
    c = getattr(params, name)
    assert c == pytest.approx(value, rel=0, abs=1e-15)
    assert c.unit == unit
    assert section in c.source, f"{name}: source {c.source!r} does not cite {section}"
    assert c.description.strip()


def test_validation_gains_are_those_of_fig4():
    assert [float(k) for k in params.K_VALIDATION] == [0.04, 0.08]
    assert [k.source for k in params.K_VALIDATION] == ["Fig. 4a", "Fig. 4b"]


def test_grid_is_5_by_5():
    assert params.GRID_ROWS * params.GRID_COLS == params.GRID_SPOTS


def test_constants_compute_like_numbers():
    assert 5 * params.T1 == pytest.approx(0.14)
    assert math.isclose(params.ALTER_DELAY - params.T1, 0.0095)
    assert isinstance(params.N_EXPERIMENT + 1, int)


def test_module_and_constants_are_read_only():
    with pytest.raises(AttributeError):
        params.T1 = 0.03
    with pytest.raises(AttributeError):
        del params.T1
    with pytest.raises(AttributeError):
        params.T1.unit = "ms"
    assert params.T1 == 0.028


def test_table_lists_every_constant_once():
    rows = params.table()
    names = [r.name for r in rows]
    assert len(names) == len(set(names))
    assert "T1" in names and "K_VALIDATION[1]" in names
    assert all(r.unit and r.source for r in rows)


def test_constants_print_as_plain_numbers():
    assert str(params.T1) == "0.028" and f"{params.N_EXPERIMENT}" == "5"
    assert "source" in repr(params.T1)
