"""``bench pose``: what it measures, on a few views (its times are not checked here)."""

from labkit.bench import pose as bench_pose


def test_the_pose_benchmark_compares_the_four_methods_on_the_same_points():
    run = bench_pose.measure(n=30, rounds=1)
    assert set(run) == {"linear", "refined", "IPPE", "ITERATIVE"}
    for seconds, mm, deg in run.values():
        assert seconds > 0 and 0 < mm < 10 and 0 < deg < 5
    # The refined pose minimises what ITERATIVE minimises; the linear one does not.
    assert run["refined"][1] <= 1.001 * run["ITERATIVE"][1]
    assert run["linear"][1] > 2 * run["refined"][1]


def test_the_printed_lines_carry_the_targets(monkeypatch):
    monkeypatch.setattr(bench_pose, "N_VIEWS", 5)
    monkeypatch.setattr(bench_pose, "ROUNDS", 1)
    lines = bench_pose.pose()
    targets = [line for line in lines if line.target]
    assert [line.unit for line in targets] == ["ms", "x"]
    assert all(line.met in (True, False) for line in targets)
