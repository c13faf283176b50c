"""The model against recorded runs, and its parameters identified from them.

The independent references: for synthetic runs, the parameters the runs were made with
(the emulator, which is the exact low-level model plus seeded position noise, driven
by the experiment function that writes the recordings); for the recordings in
``data/recordings``, the emulator's true configuration in each file's header.
"""

import json
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import labkit
from labkit import models
from labkit.alter.arm import open_arm
from labkit.alter.emulator import Emulator
from labkit.experiment import visual_loop
from labkit.identification import PARAMETERS, equivalent_delay, identify
from labkit.recording import load
from labkit.validation import Experiment, fit_metrics, load_experiment, summarize, validate

K_L = 2000.0
NOISE = 2e-5  # m, the position noise of the synthetic runs
TRUTH = models.AlterLowLevel(delay=0.0391)  # the paper's time constants, another delay
RATIO = 1.08  # the lens gain over its estimate
README = Path(__file__).resolve().parents[1] / "data" / "README.md"


def record(path, *, low=TRUTH, noise=NOISE, seed=0, gain=0.04, ratio=RATIO, cycles=200, meta=None):
    """A step run on the in-process emulator through the driver, recorded as `python -m labkit run` records it."""
    emulator = Emulator(low, noise=noise, rng=np.random.default_rng(seed))
    header = dict(controller="p", gain=gain, step=0.01, cycles=cycles, seed=seed, emulator=emulator.describe())
    arm = open_arm(emulator=emulator)
    try:
        visual_loop(arm, 0.01, gain, 5, cycles, lens_gain=K_L * ratio, lens_gain_estimate=K_L, out=path,
                    meta=header if meta is None else meta)
    finally:
        arm.close()
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    return [load_experiment(record(folder / f"run{s}.txt", seed=s)) for s in range(3)]


@pytest.fixture(scope="module")
def exact(tmp_path_factory):
    return load_experiment(record(tmp_path_factory.mktemp("exact") / "run.txt", noise=0.0))


# --- fit metrics and validation -------------------------------------------------------------


def test_the_metrics_of_a_perfect_fit_and_of_the_mean():
    y = np.sin(np.linspace(0, 3, 50))
    perfect, mean = fit_metrics(y, y), fit_metrics(y, np.full_like(y, y.mean()))
    assert perfect.nrmse == 0.0 and perfect.vaf == 100.0 and perfect.rmse == 0.0
    assert mean.nrmse == pytest.approx(1.0) and mean.vaf == pytest.approx(0.0, abs=1e-12)


def test_the_model_fits_its_own_output_exactly(exact):
    fit = validate(exact, TRUTH, lens_ratio=RATIO)
    assert fit.metrics.nrmse < 1e-12 and fit.metrics.vaf == pytest.approx(100.0, abs=1e-10)
    assert fit.experiment.source == "emulator" and fit.simulation.source == "simulation"
    # the paper's model (another delay, a correct lens-gain estimate) fits less well
    assert validate(exact).metrics.nrmse > 1e-3


def test_mean_and_spread_over_repetitions(runs):
    fits = [validate(r, TRUTH, lens_ratio=RATIO) for r in runs]
    s = summarize(fits)
    nrmse = [f.metrics.nrmse for f in fits]
    assert s.runs == 3 and s.nrmse_mean == pytest.approx(np.mean(nrmse))
    assert s.nrmse_spread == pytest.approx(np.std(nrmse, ddof=1))
    assert 99.9 < s.vaf_mean < 100.0  # 20 µm of noise on a 10 mm step


# --- identification on synthetic runs ----------------------------------------------------------


def test_noise_free_runs_give_the_parameters_back_to_1e_6(exact, tmp_path):
    found = identify(exact)
    assert found.delay.value == pytest.approx(TRUTH.delay, rel=1e-6)
    assert found.lens_ratio.value == pytest.approx(RATIO, rel=1e-6)
    # time constants other than the paper's, given to the fit as known
    other = models.AlterLowLevel(delay=0.0352, tau1=0.0035, tau2=0.0042)
    run = load_experiment(record(tmp_path / "other.txt", low=other, noise=0.0, gain=0.08))
    found = identify(run, fixed={"tau1": other.tau1, "tau2": other.tau2})
    assert found.delay.value == pytest.approx(other.delay, rel=1e-6)
    assert found.lens_ratio.value == pytest.approx(RATIO, rel=1e-6)


def test_noisy_runs_give_intervals_that_hold_the_truth(runs):
    for run in runs:
        found = identify(run)
        assert found.delay.brackets(TRUTH.delay) and found.lens_ratio.brackets(RATIO)
        assert found.sigma == pytest.approx(NOISE, rel=0.2)  # the noise level, from the residuals
        assert found.tau1.value == TRUTH.tau1 and not found.tau1.free


def test_the_intervals_shrink_with_more_repetitions(runs):
    one, three = identify(runs[0]), identify(runs)
    for name in ("delay", "lens_ratio"):
        assert three.estimates[name].stderr < 0.8 * one.estimates[name].stderr  # about 1/sqrt(3)
    assert three.delay.brackets(TRUTH.delay) and three.lens_ratio.brackets(RATIO)


def test_the_whitened_residuals_are_the_emulator_s_own_noise(runs):
    # the emulator draws six normals per report, the first for START's: its draws are the reference
    run = runs[1]
    noise = np.random.default_rng(1).normal(0.0, NOISE, (run.cycles + 1, 6))[1:, 0]
    found = identify(run)
    whitened, raw = found.residuals[0], found.errors[0]
    assert np.corrcoef(whitened, noise)[0, 1] > 0.98
    assert np.std(whitened - noise) < 0.25 * NOISE
    # the raw residuals hold the noise that went round the loop as well
    assert np.std(raw - noise) > 1.5 * np.std(whitened - noise)


def test_all_four_free_the_ticks_do_not_determine_the_delay_and_time_constants(runs):
    found = identify(runs[0], free=PARAMETERS)
    for name, true in (("delay", TRUTH.delay), ("tau1", TRUTH.tau1), ("tau2", TRUTH.tau2)):
        est = found.estimates[name]
        assert est.brackets(true) and est.relative_ci > 0.5, (name, est)
    i, j = found.free.index("delay"), found.free.index("tau2")
    assert abs(found.correlation[i, j]) > 0.9
    assert found.lens_ratio.brackets(RATIO) and found.lens_ratio.relative_ci < 0.01
    assert found.tau1.value <= found.tau2.value


def test_the_equivalent_delay_is_what_the_fit_finds_with_other_time_constants(tmp_path):
    assert equivalent_delay(TRUTH) == pytest.approx(TRUTH.delay, abs=1e-12)
    other = models.AlterLowLevel(delay=0.0352, tau1=0.0035, tau2=0.0058)
    run = load_experiment(record(tmp_path / "r.txt", low=other, noise=0.0))
    found = identify(run)  # τ1, τ2 held at the paper's
    assert found.delay.value == pytest.approx(equivalent_delay(other), abs=5e-5)
    assert abs(found.delay.value - other.delay) > 1e-3


def cost_at(run, delay):
    """The least sum of squared whitened residuals with the delay held at ``delay``, by a separate fit."""
    return float(np.sum(identify(run, free=("lens_ratio",), fixed={"delay": delay}).residuals[0] ** 2))


def test_the_delay_profile_re_fits_the_other_parameters_at_each_delay(runs):
    found = identify(runs[0], profile=True)
    delays, chi2 = found.profile
    assert chi2.min() > -1e-6 and abs(delays[np.argmin(chi2)] - found.delay.value) < 0.028 / 32
    least = float(np.sum(found.residuals[0] ** 2))
    sigma2 = found.sigma ** 2
    for i in (10, 40, 70):  # against a fit of the lens ratio alone with the delay held there
        assert chi2[i] == pytest.approx((cost_at(runs[0], delays[i]) - least) / sigma2, rel=1e-3, abs=1e-3)
    # the ends of the interval are where the profile crosses the 95 % level
    lo, hi = found.profile_interval
    assert lo < found.delay.value < hi
    for end in (lo, hi):
        assert (cost_at(runs[0], end) - least) / sigma2 == pytest.approx(3.841, abs=0.02)
    assert found.profile_interval[0] <= TRUTH.delay <= found.profile_interval[1]
    assert identify(runs[0], free=("lens_ratio",)).profile is None
    assert identify(runs[0]).profile_interval is None


# --- the recordings in data/recordings ---------------------------------------------------------

RECORDINGS = sorted(p.name for p in (labkit.data_path("recordings")).glob("*.txt"))


def test_there_are_recordings_for_both_gains_of_fig_4_and_a_ramp():
    gains = [load(labkit.data_path("recordings", name)).meta["gain"] for name in RECORDINGS]
    assert gains.count(0.04) == 3 and gains.count(0.08) == 3
    assert any(load(labkit.data_path("recordings", name)).meta.get("ramp") for name in RECORDINGS)
    assert sum(labkit.data_path("recordings", name).stat().st_size for name in RECORDINGS) < 1_000_000


@pytest.mark.parametrize("name", RECORDINGS)
def test_each_recording_is_an_emulator_run_listed_with_its_command(name):
    run = load_experiment(labkit.data_path("recordings", name))
    assert run.source == "emulator" and run.emulator is not None and run.vision == "emulated"
    text = README.read_text()
    row = next((line for line in text.splitlines() if f"`recordings/{name}`" in line), None)
    assert row is not None, f"{name} has no row in data/README.md"
    assert "emulator" in row and f"--out data/recordings/{name}" in row
    seed = re.search(r"--seed (\d+)", row)
    assert seed and int(seed.group(1)) == run.meta["seed"]


def test_with_the_time_constants_free_the_delay_s_profile_holds_the_true_delay():
    # the ticks fix only the delay's whole ticks and the fraction left at the next: a wide interval
    run = load_experiment(labkit.data_path("recordings", "fig4b-k008-seed4.txt"))
    found = identify(run, free=PARAMETERS, profile=True)
    lo, hi = found.profile_interval
    assert lo <= run.true_low_level.delay <= hi and hi - lo > 0.01
    assert hi < 2 * run.T1  # not two whole ticks
    assert not identify(run).delay.brackets(run.true_low_level.delay)  # τ1, τ2 held at the paper's


@pytest.mark.parametrize("name", RECORDINGS)
def test_identification_brackets_each_recording_s_true_values(name):
    run = load_experiment(labkit.data_path("recordings", name))
    found = identify(run)
    assert found.lens_ratio.brackets(run.lens_ratio)
    # with τ1, τ2 at the paper's, the delay the ticks show is the true arm's equivalent
    assert found.delay.brackets(equivalent_delay(run.true_low_level))
    assert found.sigma == pytest.approx(run.emulator["noise"], rel=0.25)


# --- bad input ---------------------------------------------------------------------------------


def with_header(path, out, **entries):
    """A copy of the recording at ``path`` with header entries set (``None``: removed)."""
    lines = path.read_text().splitlines(keepends=True)
    kept = [line for line in lines if not (line.startswith("# ") and line[2:].split(" = ")[0] in entries)]
    added = [f"# {k} = {json.dumps(v)}\n" for k, v in entries.items() if v is not None]
    out.write_text("".join(kept[:1] + added + kept[1:]))
    return out


def test_a_recording_of_another_experiment_is_refused_by_name(tmp_path):
    # visual_loop alone writes no gain or step: the model cannot be run for it
    path = record(tmp_path / "bare.txt", meta={"operator": "someone"})
    with pytest.raises(ValueError, match=r"bare.txt: the header has no 'gain' \(the proportional gain K, "
                                         r"\(m/tick\)/m\), 'step' \(the object's step, m\), 'cycles'"):
        load_experiment(path)
    other = with_header(path, tmp_path / "smith.txt", controller="smith", gain=0.05, step=0.01, cycles=200)
    with pytest.raises(ValueError, match=r"smith.txt: header controller: controller must be one of \['p', 'pid'\]"):
        load_experiment(other)
    six = with_header(path, tmp_path / "six.txt", controller="p", gain=0.05, step=0.01, cycles=200, axis="w")
    with pytest.raises(ValueError, match=r"six.txt: header axis: axis must be one of"):
        load_experiment(six)


def test_a_run_shorter_than_its_header_or_with_flagged_cycles_is_refused(tmp_path):
    path = record(tmp_path / "r.txt")
    lines = path.read_text().splitlines(keepends=True)
    body = [i for i, line in enumerate(lines) if not line.startswith("#")]
    short = tmp_path / "short.txt"
    short.write_text("".join(lines[:body[120]]))
    with pytest.raises(ValueError, match=r"short.txt holds 120 rows where its header says 200 cycles ran"):
        load_experiment(short)
    flagged = tmp_path / "flagged.txt"
    row = lines[body[30]].split()
    row[-1] = "8.0"  # speed-limited
    lines[body[30]] = " ".join(row) + "\n"
    flagged.write_text("".join(lines))
    with pytest.raises(ValueError, match=r"cycle 30 has flags 8 \(speed-limited\)"):
        load_experiment(flagged)


def test_mismatched_lengths_and_bad_arguments_are_refused():
    with pytest.raises(ValueError, match=r"measured and model must be 1-D of the same length >= 2, m, got 3 and 2"):
        fit_metrics([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match=r"measured must vary"):
        fit_metrics([1.0, 1.0], [1.0, 2.0])
    with pytest.raises(TypeError, match=r"experiments must be an Experiment or a non-empty list"):
        identify([])
    with pytest.raises(TypeError, match=r"experiment must be an Experiment"):
        validate("fig4a.txt")


# --- garbage files -----------------------------------------------------------------------------

HEADER_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(), st.text(max_size=5),
                          st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(),
                                                                                max_size=2))
ROW_TOKENS = st.one_of(st.floats(), st.sampled_from(["nan", "inf", "-inf", "x", "1e999", "", "0"]))


def _good_text() -> str:
    with tempfile.TemporaryDirectory() as folder:
        return record(Path(folder) / "good.txt", cycles=20).read_text()


GOOD = None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(changes=st.dictionaries(st.sampled_from(["T1", "n", "axis", "controller", "gain", "step", "cycles",
                                                "lens_gain", "lens_gain_estimate", "ramp", "ki", "source",
                                                "emulator", "vision"]), HEADER_VALUES, max_size=4),
       row=st.integers(0, 25), tokens=st.lists(ROW_TOKENS, max_size=24), cut=st.integers(0, 4000),
       raw=st.binary(max_size=64))
def test_garbage_files_are_read_or_refused_with_a_value_error(changes, row, tokens, cut, raw):
    global GOOD
    GOOD = GOOD or _good_text()
    lines = GOOD.splitlines(keepends=True)
    for i, line in enumerate(lines):
        key = line[2:].split(" = ")[0] if line.startswith("# ") else None
        if key in changes:
            lines[i] = f"# {key} = {json.dumps(changes[key])}\n"
    if tokens and row + 20 < len(lines):
        lines[-1 - row] = " ".join(str(t) for t in tokens) + "\n"
    variants = ["".join(lines), "".join(lines)[:cut], raw.decode("latin-1")]
    with tempfile.TemporaryDirectory() as folder:
        for k, text in enumerate(variants):
            path = Path(folder) / f"v{k}.txt"
            path.write_bytes(text.encode("utf-8", "surrogateescape") if k < 2 else raw)
            try:
                run = load_experiment(path)
            except ValueError:
                continue  # a RecordingError or a refused header: both ValueErrors that name the file
            assert isinstance(run, Experiment) and np.all(np.isfinite(run.x)) and run.cycles >= 12
