"""The model against recorded runs: the model validation of Fig. 4.

A recording of ``python -m labkit run`` (:mod:`labkit.recording`, written by
:func:`labkit.experiment.visual_loop`) says in its header what experiment it holds: T1,
``n``, the controller and its gain, the object's step (and ramp), the axis, the lens
gain ``K_l`` and the estimate ``K̂_l`` the vision divided by. :func:`load_experiment`
reads that back (and refuses a recording that does not say it), :func:`validate` runs
the multirate model of Fig. 3 (:func:`labkit.sim.simulate`) for the same input and
compares it with the acknowledged positions at the ticks, and :func:`summarize` gives
the metrics over repeated runs. :mod:`labkit.identification` fits the model's
parameters to the same recordings.

Fit metrics, for a measured response ``y`` and the model's ``ŷ`` at the same ticks:

* **NRMSE** (normalised root-mean-square error) = ``‖y − ŷ‖ / ‖y − mean(y)‖``: the
  error's size relative to the response's own variation; 0 is a perfect fit, 1 no
  better than the mean.
* **VAF** (variance accounted for) = ``100 % · (1 − var(y − ŷ) / var(y))``: 100 % is a
  perfect fit.

A recording made through the emulator says so (``source = "emulator"``), and so does
every result made from it; the same functions take a robot's recording of the same
format unchanged.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labkit import _checks
from labkit.models import AlterLowLevel, check_n

__all__ = ["LENS_RATIO_RANGE", "Experiment", "load_experiment", "FitMetrics", "fit_metrics", "RunFit", "validate",
           "Summary", "summarize"]

#: The range of ``K_l/K̂_l`` a model may take: the lens-gain estimate within a factor 4.
LENS_RATIO_RANGE = (0.25, 4.0)
#: The header entries the model needs, and what each is.
_NEEDED = {"T1": "the low-level period, s", "n": "T2/T1", "axis": "the loop's axis",
           "controller": "the controller, p or pid", "gain": "the proportional gain K, (m/tick)/m",
           "step": "the object's step, m", "cycles": "the T1 cycles run",
           "lens_gain": "the lens gain K_l, px/m", "lens_gain_estimate": "the estimate K̂_l, px/m"}
_AXES = ("x", "y", "z", "rx", "ry", "rz")


@dataclass(frozen=True)
class Experiment:
    """A recorded run, read back as the experiment it describes (made by :func:`load_experiment`).

    Attributes
    ----------
    path : pathlib.Path or None
        The recording.
    source : str
        ``"robot"``, ``"emulator"`` or ``"simulation"``.
    T1 : float
        The low-level period, s.
    n : int
        ``T2/T1``.
    axis : str
        The loop's axis.
    controller : str
        ``"p"`` or ``"pid"``.
    gain, ki, kd : float
        The controller's gains (``ki``, ``kd`` zero for ``"p"``).
    step : float
        The object's step at t = 0, m.
    ramp : float
        The object's speed from t = 0, m/s (0: a step only).
    lens_gain, lens_gain_estimate : float
        ``K_l`` and ``K̂_l`` of the vision, px/m.
    t : ndarray, shape (K,)
        When each acknowledged position holds: the end of its cycle, s from the start.
    x : ndarray, shape (K,)
        The acknowledged positions on the axis, as recorded, m (rad for a rotation).
    start : float
        The position at rest before the first correction: the mean of the rows before
        it, m.
    vision : str
        Where the measurements came from: ``"emulated"`` (from the acknowledged
        position) or a frame source's kind.
    emulator : dict or None
        The emulator's configuration from the header (its true delay, ``tau1``,
        ``tau2``, noise...), None for a robot.
    meta : dict
        The whole header.
    """

    path: Path | None
    source: str
    T1: float
    n: int
    axis: str
    controller: str
    gain: float
    ki: float
    kd: float
    step: float
    ramp: float
    lens_gain: float
    lens_gain_estimate: float
    t: np.ndarray
    x: np.ndarray
    start: float
    vision: str = "emulated"
    emulator: dict | None = None
    meta: dict = field(default_factory=dict, repr=False)

    @property
    def cycles(self) -> int:
        """The number of cycles compared with the model."""
        return len(self.x)

    @property
    def lens_ratio(self) -> float:
        """``K_l/K̂_l`` as the header gives it (the emulated vision's own, 1)."""
        return self.lens_gain / self.lens_gain_estimate

    @property
    def true_low_level(self) -> AlterLowLevel | None:
        """The emulator's true low level from the header (None for a robot)."""
        if not self.emulator:
            return None
        e = self.emulator
        return AlterLowLevel(T1=e.get("T1", self.T1), delay=e["delay"], tau1=e["tau1"], tau2=e["tau2"])

    @property
    def label(self) -> str:
        """A short description: the controller, the input, the seed, the source."""
        what = f"{self.controller.upper()} K = {self.gain:g}"
        move = f"step {self.step * 1e3:g} mm" + (f" + ramp {self.ramp * 1e3:g} mm/s" if self.ramp else "")
        seed = f", seed {self.meta['seed']}" if "seed" in self.meta else ""
        return f"{what}, {move}{seed} ({self.source})"

    def motion(self):
        """The object's motion, ``step + ramp·t`` from t = 0 (a :mod:`labkit.motion` object)."""
        from labkit import motion

        if not self.ramp:
            return motion.Step(self.step)
        end = (self.cycles + 2) * self.T1  # past the last tick the model is run to
        return motion.Samples([0.0, end], [self.step, self.step + self.ramp * end])

    def make_controller(self):
        """A fresh controller as the run used it, at ``T2 = n·T1``."""
        from labkit.controllers import PID, proportional

        T2 = self.n * self.T1
        if self.controller == "p":
            return proportional(self.gain, T2)
        return PID(self.gain, self.ki, self.kd, dt=T2)


def _header_value(path, meta, key, check):
    """A header entry, checked; a bad one is a ValueError naming the file and the entry."""
    try:
        return check(meta[key])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: header {key}: {exc}") from None


def _flag_names(flags: int) -> str:
    """A cycle's flags in words (:data:`labkit.alter.arm.FLAG_NAMES`)."""
    from labkit.alter.arm import FLAG_NAMES

    said = [name for bit, name in FLAG_NAMES.items() if flags & bit]
    return ", ".join(said) if said else "unknown"


def load_experiment(source) -> Experiment:
    """Read a recording as the experiment it describes, ready for the model.

    Parameters
    ----------
    source : str, os.PathLike or labkit.recording.Recording
        A recording of the 1-DOF visual loop (``python -m labkit run --out FILE``), from
        a robot or the emulator, or one already loaded.

    Returns
    -------
    Experiment
        Its first ``cycles`` rows (the stop's ramp after them is left out).

    Raises
    ------
    TypeError
        If ``source`` is neither a path nor a Recording.
    FileNotFoundError
        If there is no such file.
    ValueError
        If the file is not a well-formed recording (a
        :class:`~labkit.recording.RecordingError`), or it is not a recording of this
        experiment: a header entry the model needs missing or out of range (T1 s, n,
        the controller and gain, the step m, the cycles, the lens gains px/m), fewer rows
        than cycles, cycles missing or flagged (limited, refused, missed: the model has
        no limits), or positions that are not finite.
    """
    from labkit.recording import Recording, load

    if isinstance(source, (str, os.PathLike)):
        source = load(source)
    rec = _checks.instance("source", source, Recording, "a path or a labkit.recording.Recording")
    path, meta = rec.path.name, rec.meta
    missing = [f"{k!r} ({what})" for k, what in _NEEDED.items() if k not in meta]
    if missing:
        them = "it" if len(missing) == 1 else "them"
        raise ValueError(f"{path}: the header has no {', '.join(missing)}: the model needs {them}; a recording "
                         f"of `python -m labkit run` has {them}")

    def get(key, check):
        return _header_value(path, meta, key, check)

    T1 = get("T1", lambda v: _checks.number("T1", v, minimum=1e-3, maximum=1.0, unit="s"))
    n = get("n", check_n)
    axis = get("axis", lambda v: _checks.choice("axis", v, _AXES))
    controller = get("controller", lambda v: _checks.choice("controller", v, ("p", "pid")))
    gain = get("gain", lambda v: _checks.number("gain", v, minimum=-10.0, maximum=10.0, unit="(m/tick)/m"))
    step = get("step", lambda v: _checks.number("step", v, minimum=-1.0, maximum=1.0, unit="m"))
    cycles = get("cycles", lambda v: _checks.integer("cycles", v, minimum=2 * n + 2, maximum=100_000))
    K_l = get("lens_gain", lambda v: _checks.number("lens_gain", v, minimum=0.0, strict=True, unit="px/m"))
    K_hat = get("lens_gain_estimate", lambda v: _checks.number("lens_gain_estimate", v, minimum=0.0, strict=True,
                                                              unit="px/m"))
    extra = {k: _header_value(path, {k: meta.get(k, 0.0)}, k, lambda v, k=k, u=u: _checks.number(
        k, v, minimum=-lim, maximum=lim, unit=u)) for k, u, lim in (("ramp", "m/s", 1.0), ("ki", "", 10.0),
                                                                      ("kd", "", 10.0))}
    vision = meta.get("vision", {"kind": "emulated"})
    vision = vision.get("kind", "?") if isinstance(vision, dict) else str(vision)
    x, start = _rows(rec, path, axis, cycles)
    # an acknowledged position is where the arm is at the end of its cycle: tick k + 1
    emulator = meta.get("emulator") if isinstance(meta.get("emulator"), dict) else None
    return Experiment(path=rec.path, source=rec.source, T1=T1, n=n, axis=axis, controller=controller, gain=gain,
                      ki=extra["ki"], kd=extra["kd"], step=step, ramp=extra["ramp"], lens_gain=K_l,
                      lens_gain_estimate=K_hat, t=(np.arange(cycles) + 1) * T1, x=x, start=start, vision=vision,
                      emulator=emulator, meta=dict(meta))


def _rows(rec, path, axis, cycles):
    """The acknowledged positions of the first ``cycles`` rows and the rest level before the first correction."""
    missing = [c for c in (axis, f"sent_{axis}", "seq", "flags") if c not in rec.columns]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(missing)}: not a recording of the visual loop on {axis}")
    if len(rec) < cycles:
        raise ValueError(f"{path} holds {len(rec)} rows where its header says {cycles} cycles ran: the run "
                         "ended early (a fault, or the file was cut)")
    x, sent = rec[axis][:cycles], rec[f"sent_{axis}"][:cycles]
    seq, flags = rec["seq"][:cycles], rec["flags"][:cycles]
    if np.any(np.diff(seq) != 1):
        k = int(np.flatnonzero(np.diff(seq) != 1)[0]) + 1
        raise ValueError(f"{path}: cycle {k} is numbered {seq[k]:.0f} after {seq[k - 1]:.0f}: cycles are missing")
    if np.any(flags != 0):
        k = int(np.flatnonzero(flags != 0)[0])
        raise ValueError(f"{path}: cycle {k} has flags {flags[k]:g} ({_flag_names(int(flags[k]))}): the model "
                         "has no limits, faults, refusals or late ticks; compare only runs without them")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(sent))):
        raise ValueError(f"{path}: the positions or corrections on {axis} are not all finite")
    # START's reading of the position is not recorded: where the arm rested before it moved stands for it
    moving = np.flatnonzero(sent != 0.0)
    rest = x[:moving[0]] if moving.size else x
    if rest.size == 0:
        raise ValueError(f"{path}: a correction was sent in the first cycle: no position at rest to start from")
    return x.copy(), float(np.mean(rest))


@dataclass(frozen=True)
class FitMetrics:
    """How well a model's response fits a measured one (see the module docstring).

    Attributes
    ----------
    nrmse : float
        ``‖y − ŷ‖ / ‖y − mean(y)‖``, dimensionless (0: a perfect fit).
    vaf : float
        ``100 · (1 − var(y − ŷ)/var(y))``, % (100: a perfect fit).
    rmse : float
        ``sqrt(mean((y − ŷ)²))``, in the responses' unit (m).
    """

    nrmse: float
    vaf: float
    rmse: float


def fit_metrics(measured, model) -> FitMetrics:
    """NRMSE, VAF and RMS error of ``model`` against ``measured``, sample by sample.

    Parameters
    ----------
    measured, model : array_like, shape (K,)
        The two responses at the same instants, m, ``K >= 2``; ``measured`` not constant.

    Returns
    -------
    FitMetrics

    Raises
    ------
    TypeError
        If either holds something other than real numbers.
    ValueError
        If they are not 1-D of the same length of at least 2, not finite, or
        ``measured`` is constant (nothing to explain).
    """
    y = _checks.real_array("measured", measured, unit="m")
    y_hat = _checks.real_array("model", model, unit="m")
    if y.shape != y_hat.shape or y.size < 2:
        raise ValueError(f"measured and model must be 1-D of the same length >= 2, m, got {y.size} and {y_hat.size}")
    spread = np.linalg.norm(y - y.mean())
    if spread == 0.0:
        raise ValueError("measured must vary (it is constant): NRMSE and VAF compare variations")
    e = y - y_hat
    return FitMetrics(nrmse=float(np.linalg.norm(e) / spread), vaf=float(100.0 * (1.0 - np.var(e) / np.var(y))),
                      rmse=float(np.sqrt(np.mean(e ** 2))))


@dataclass(frozen=True)
class RunFit:
    """One recorded run against the model (made by :func:`validate`).

    Attributes
    ----------
    experiment : Experiment
        The run.
    t : ndarray, shape (K,)
        The ticks, s.
    measured, model, residual : ndarray, shape (K,)
        The acknowledged positions relative to ``experiment.start``, the model's at the
        same ticks, and their difference, m.
    metrics : FitMetrics
        NRMSE, VAF, RMSE.
    simulation : labkit.sim.SimResult
        The model's run (its continuous trace ``t``, ``x_c`` for plots).
    """

    experiment: Experiment
    t: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    residual: np.ndarray
    metrics: FitMetrics
    simulation: object = field(repr=False)


def _simulate(exp: Experiment, low_level: AlterLowLevel, lens_ratio: float, x_o=None, points_per_tick: int = 1):
    """The model of the run (``x_o``: another object motion), to the tick after the last cycle."""
    from labkit.sim import simulate

    return simulate(exp.motion() if x_o is None else x_o, exp.make_controller(), exp.n,
                    (exp.cycles + 1) * exp.T1, lens_gain=lens_ratio * exp.lens_gain_estimate,
                    lens_gain_estimate=exp.lens_gain_estimate, low_level=low_level,
                    points_per_tick=points_per_tick)


def _check_experiment(name, value) -> Experiment:
    return _checks.instance(name, value, Experiment, "an Experiment (labkit.validation.load_experiment)")


def _check_model(low_level, lens_ratio, T1):
    low_level = AlterLowLevel(T1=T1) if low_level is None else _checks.instance(
        "low_level", low_level, AlterLowLevel, "a labkit.models.AlterLowLevel")
    lo, hi = LENS_RATIO_RANGE
    return low_level, _checks.number("lens_ratio K_l/K̂_l", lens_ratio, minimum=lo, maximum=hi)


def validate(experiment: Experiment, low_level: AlterLowLevel | None = None, lens_ratio: float = 1.0) -> RunFit:
    """Run the model for a recorded run's input and compare it with the run (Fig. 4).

    The acknowledged position of cycle ``k`` is the arm's position at the end of the
    cycle, tick ``k + 1`` of :func:`labkit.sim.simulate`; both are taken relative to
    where the arm rested before its first correction.

    Parameters
    ----------
    experiment : Experiment
        The run (:func:`load_experiment`).
    low_level : AlterLowLevel, optional
        The model's low level (default: the paper's, at the run's T1).
    lens_ratio : float
        The model's ``K_l/K̂_l`` (default 1: the paper's model, a correct estimate), 0.25…4.

    Returns
    -------
    RunFit

    Raises
    ------
    TypeError
        If ``experiment`` or ``low_level`` is of the wrong type, or ``lens_ratio`` not a number.
    ValueError
        If ``lens_ratio`` is out of range, or the model diverges for the run (an
        unstable loop).
    """
    exp = _check_experiment("experiment", experiment)
    low_level, lens_ratio = _check_model(low_level, lens_ratio, exp.T1)
    sim = _simulate(exp, low_level, lens_ratio, points_per_tick=28)
    if sim.diverged:
        raise ValueError(f"the model diverges for {exp.path.name if exp.path else 'this run'} "
                         f"(K = {exp.gain:g}, K_l/K̂_l = {lens_ratio:g}): an unstable loop has no response to compare")
    model = sim.x_c1[1:exp.cycles + 1]
    measured = exp.x - exp.start
    return RunFit(experiment=exp, t=exp.t, measured=measured, model=model, residual=measured - model,
                  metrics=fit_metrics(measured, model), simulation=sim)


@dataclass(frozen=True)
class Summary:
    """Fit metrics over repetitions: mean and spread (the sample standard deviation).

    Attributes
    ----------
    runs : int
        How many.
    nrmse_mean, nrmse_spread : float
        NRMSE, dimensionless.
    vaf_mean, vaf_spread : float
        VAF, %.
    """

    runs: int
    nrmse_mean: float
    nrmse_spread: float
    vaf_mean: float
    vaf_spread: float


def summarize(fits) -> Summary:
    """Mean ± spread of the fit metrics of repeated runs.

    Parameters
    ----------
    fits : sequence of RunFit or FitMetrics
        At least two runs.

    Returns
    -------
    Summary
        The spread is the sample standard deviation (``ddof = 1``).

    Raises
    ------
    TypeError
        If ``fits`` is not a sequence of RunFit or FitMetrics.
    ValueError
        If it holds fewer than two.
    """
    if not isinstance(fits, (list, tuple)) or not all(isinstance(f, (RunFit, FitMetrics)) for f in fits):
        raise TypeError(f"fits must be a list of RunFit or FitMetrics, got {_checks._got(fits)}")
    if len(fits) < 2:
        raise ValueError(f"fits must hold at least 2 runs for a spread, got {len(fits)}")
    m = [f.metrics if isinstance(f, RunFit) else f for f in fits]
    nrmse, vaf = np.array([x.nrmse for x in m]), np.array([x.vaf for x in m])
    return Summary(runs=len(m), nrmse_mean=float(nrmse.mean()), nrmse_spread=float(nrmse.std(ddof=1)),
                   vaf_mean=float(vaf.mean()), vaf_spread=float(vaf.std(ddof=1)))

