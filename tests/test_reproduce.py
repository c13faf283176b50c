"""``python -m labkit reproduce``: the table, the JSON and the figures."""

import json
import math

import control
import numpy as np
import pytest

from labkit import cli, params, report, reproduce


@pytest.fixture(scope="module")
def rep():
    return reproduce.reproduce()


def test_numbers_against_the_paper(rep):
    assert abs(rep.best_gain - params.K_BEST) <= rep.gain_resolution + 1e-12
    # eq. (2) for (z - 0.1)^5, derived by hand in test_controllers_pole_placement.py
    q0 = 0.58784 / 5
    pp = rep.pole_placement
    assert (pp["q0"], pp["q1"], pp["q2"], pp["p1"], pp["p2"]) == pytest.approx(
        (q0, 5.4e-4, -1e-5, 0.5, q0 + 0.01216), rel=1e-10
    )
    assert rep.characteristic_error < 1e-9
    assert max(abs(p - 0.1) for p in rep.closed_loop_poles) < 1e-2
    assert isinstance(rep.paper_plant, control.TransferFunction)
    assert isinstance(rep.exact_plant, control.TransferFunction)
    assert rep.paper_plant.num[0][0].tolist() == [4.0, 1.0]
    assert rep.paper_plant.den[0][0].tolist() == [1.0, -1.0, 0.0]
    assert rep.paper_plant.dt == rep.exact_plant.dt == pytest.approx(rep.T2)
    # exact resampling: numerator close to, not equal to, 4z + 1, same total gain 5
    num = np.asarray(rep.exact_plant.num[0][0])
    assert len(num) == 2 and abs(num[0] - 4) < 0.1 and sum(num) == pytest.approx(5.0, rel=1e-9)


def test_every_controller_has_metrics_on_both_models(rep):
    names = [c.name for c in rep.controllers]
    assert names == ["P (paper K)", "P (our K)", "pole placement", "P + Smith", "PID + Smith"]
    for c in rep.controllers:
        assert c.reduced.stable and c.reduced.settled
        assert c.multirate.settled and c.multirate.settling_time < 2.0
        assert c.multirate_t2.settled


def test_multirate_is_also_measured_at_the_t2_samples(rep):
    # same sampling and quadrature as the reduced model: the IAEs agree closely there,
    # while the continuous camera position gives a smaller integral (P, K = 0.05:
    # 28.35 reduced, 28.41 multirate at T2, 25.03 multirate continuous, mm·s)
    p = rep.controllers[0]
    assert p.multirate_t2.iae == pytest.approx(p.reduced.iae, rel=0.01)
    assert p.multirate.iae < 0.92 * p.multirate_t2.iae
    assert 1000 * p.reduced.iae == pytest.approx(28.35, abs=0.01)
    assert 1000 * p.multirate_t2.iae == pytest.approx(28.41, abs=0.01)
    assert 1000 * p.multirate.iae == pytest.approx(25.03, abs=0.01)
    text = report.format_text(rep)
    assert "multirate model, camera at the T2 samples" in text
    assert f"{1000 * p.multirate_t2.iae:.2f}" in text


def test_the_papers_statements_are_checked(rep):
    assert [c.verdict for c in rep.checks] == ["agrees", "agrees", "mixed"], [c.evidence for c in rep.checks]
    assert [c.agrees for c in rep.checks] == [True, True, False]
    pid = rep.checks[2]
    # settling agrees with "no improvement"; IAE (22 % lower) and the continuous
    # overshoot (25 %) do not say the same thing, and the evidence shows all three
    assert "settles" in pid.test and "overshoots" in pid.test and "IAE" in pid.test
    assert "-22 %" in pid.evidence and "25.5 %" in pid.evidence


def test_pid_smith_is_labelled_with_its_zero_integral_gain(rep):
    assert rep.pid["Ki"] == 0.0
    design = [c for c in rep.controllers if c.name == "PID + Smith"][0].design
    assert "Ki = 0" in design and "PD + Smith" in design


@pytest.mark.parametrize("n", range(3, 10))
def test_reproduce_runs_for_every_n(n):
    r = reproduce.reproduce(n)
    assert r.n == n and r.T2 == pytest.approx(n * params.T1)
    assert r.characteristic_error < 1e-9
    assert all(c.reduced.stable for c in r.controllers)
    assert len(np.asarray(r.exact_plant.den[0][0])) == 3  # residual pair cancelled


def test_text_and_json(rep, capsys):
    text = report.format_text(rep)
    # our computed values, not the paper's line "K = 0.05"
    assert f"ours  : K = {rep.best_gain:g}" in text and rep.best_gain != params.K_BEST
    assert f"q0 = {rep.pole_placement['q0']:.6g}" in text and "q0 = 0.117568" in text
    data = report.as_json(rep)
    back = json.loads(json.dumps(data))
    assert back["best_gain"]["paper"] == 0.05
    assert back["pole_placement"]["ours"]["p1"] == pytest.approx(0.5)
    assert all(
        v is None or isinstance(v, bool) or math.isfinite(v)
        for c in back["controllers"] for m in (c["reduced"], c["multirate_t2"], c["multirate"]) for v in m.values()
    )
    assert [c["verdict"] for c in back["checks"]] == ["agrees", "agrees", "mixed"]
    assert back["reduced_model"]["paper"] == {"num": [4.0, 1.0], "den": [1.0, -1.0, 0.0]}


def test_cli_json_and_figures(tmp_path, capsys):
    assert cli.main(["reproduce", "--json", "--figures", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n"] == 5
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["fig4_validation.png", "fig7_reduced_model.png", "fig8_controllers.png"]
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rounding_of_the_model_moves_the_five_fold_pole(rep):
    # a five-fold root moves like eps^(1/5): the 1.5 % change of 4z + 1 moves it far
    r = max(abs(p) for p in rep.rounded_design_on_exact_poles)
    assert 0.2 < r < 1.0
    assert rep.exact_pole_placement["p1"] == pytest.approx(0.5)  # p1 = 1 - 0.5 for any B (z^4 coefficient)
    assert rep.exact_pole_placement["q0"] != pytest.approx(rep.pole_placement["q0"], rel=1e-6)


def test_cli_figures_into_an_existing_file_is_a_clear_error(rep, tmp_path, capsys):
    f = tmp_path / "taken.png"
    f.write_bytes(b"x")
    assert cli.main(["reproduce", "--figures", str(f)]) == 2
    err = capsys.readouterr().err
    assert "not a directory" in err and "Traceback" not in err
    with pytest.raises(NotADirectoryError, match="not a directory"):
        report.write_figures(rep, f)
    with pytest.raises(TypeError, match="Reproduction"):
        report.write_figures(None, tmp_path)
    # a directory below a file cannot be created: also a message, not a traceback
    assert cli.main(["reproduce", "--json", "--figures", str(f / "sub")]) == 2
    err = capsys.readouterr().err
    assert ("cannot be created" in err or "cannot write into" in err) and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_write_figures_leaves_the_matplotlib_backend_alone(rep, tmp_path, monkeypatch):
    import matplotlib
    import matplotlib.pyplot as plt

    def forbidden(*args, **kwargs):
        raise AssertionError("write_figures must not switch the backend or use pyplot")

    backend = matplotlib.get_backend()
    monkeypatch.setattr(matplotlib, "use", forbidden)
    for name in ("figure", "subplots", "close", "savefig"):
        monkeypatch.setattr(plt, name, forbidden)
    files = report.write_figures(rep, tmp_path)
    assert len(files) == 3 and matplotlib.get_backend() == backend
