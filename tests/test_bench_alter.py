"""The real-time benchmark of the ALTER driver, on a short run: every cycle recorded, in order.

Its timings depend on the machine, so they are not asserted here; only what the
recording holds is.
"""

from labkit.bench import alter as bench_alter


def _by_name(results, prefix):
    found = [m for m in results if m.name.startswith(prefix)]
    assert len(found) == 1, [m.name for m in results]
    return found[0]


def test_short_run_records_every_cycle_in_order(monkeypatch):
    monkeypatch.setenv(bench_alter.CYCLES_VARIABLE, "60")
    results = bench_alter.alter()
    recorded = _by_name(results, "recorded cycles")
    assert recorded.value == 60 and recorded.met is True
    gaps = _by_name(results, "sequence gaps")
    assert gaps.value == 0 and gaps.met is True
    assert "'emulator'" in results[0].name  # the recording says where its data came from


def test_cycle_count_must_be_a_usable_number(monkeypatch):
    import pytest

    monkeypatch.setenv(bench_alter.CYCLES_VARIABLE, "ten")
    with pytest.raises(ValueError, match="LABKIT_BENCH_ALTER_CYCLES must be a whole number of cycles"):
        bench_alter.cycles_to_run()
    monkeypatch.setenv(bench_alter.CYCLES_VARIABLE, "2")
    with pytest.raises(ValueError, match="must be 3 to"):
        bench_alter.cycles_to_run()
    monkeypatch.delenv(bench_alter.CYCLES_VARIABLE)
    assert bench_alter.cycles_to_run() == bench_alter.DEFAULT_CYCLES
