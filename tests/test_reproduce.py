"""``python -m labkit reproduce``: the table, the JSON and the figures."""

import json
import math

import pytest

from labkit import cli, params, reproduce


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
    assert rep.paper_plant == ([4.0, 1.0], [1.0, -1.0, 0.0])
    # exact resampling: numerator close to, not equal to, 4z + 1, same total gain 5
    num = rep.exact_plant[0]
    assert len(num) == 2 and abs(num[0] - 4) < 0.1 and sum(num) == pytest.approx(5.0, rel=1e-9)


def test_every_controller_has_metrics_on_both_models(rep):
    names = [c.name for c in rep.controllers]
    assert names == ["P (paper K)", "P (our K)", "pole placement", "P + Smith", "PID + Smith"]
    for c in rep.controllers:
        assert c.reduced.stable and c.reduced.settled
        assert c.multirate.settled and c.multirate.settling_time < 2.0


def test_the_papers_statements_are_checked(rep):
    assert len(rep.checks) == 3
    assert all(c.agrees for c in rep.checks), [c.evidence for c in rep.checks if not c.agrees]


def test_text_and_json(rep, capsys):
    text = reproduce.format_text(rep)
    assert "K = 0.05" in text and "q0 = 0.117568" in text
    data = reproduce.as_json(rep)
    back = json.loads(json.dumps(data))
    assert back["best_gain"]["paper"] == 0.05
    assert back["pole_placement"]["ours"]["p1"] == pytest.approx(0.5)
    assert all(
        v is None or isinstance(v, bool) or math.isfinite(v)
        for c in back["controllers"] for m in (c["reduced"], c["multirate"]) for v in m.values()
    )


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
