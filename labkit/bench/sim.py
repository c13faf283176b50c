"""Benchmarks of the multirate simulator against python-control (and bdsim, if installed).

The peer is the same closed loop (P control, K = 0.05, n = 5, a unit step, 28 s =
1,000 T1 ticks) built the way python-control documents for mixed rates: everything at
one fine fixed step ``h``, the sample-and-hold logic of the two rates in a discrete
nonlinear I/O system, the arm and the transport delay as LTI blocks, simulated with
``input_output_response``. ``h = 0.5 ms`` is the coarsest step that divides both 28 ms
and 37.5 ms (and the 9.5 ms between them), so the peer is exact too and both runs give
the same T2 samples; the benchmark prints their largest difference as a check.
"""

from __future__ import annotations

import importlib.util

import control
import numpy as np

from labkit import models, params, sim
from labkit.batch import simulate_batch
from labkit.bench import Measurement, benchmark, best_time

K = params.K_BEST  # the paper's best proportional gain (§4.2)
N = params.N_EXPERIMENT  # T2 = 5·T1, as in the experiments (§3.2)
TICKS = 1000  # 28 s of loop time: the timed run
H = 0.0005  # s: fine step of the python-control peer, the coarsest dividing 28 ms and 37.5 ms


def python_control_loop(K: float = K, n: int = N, ticks: int = TICKS, h: float = H):
    """The Fig. 3 loop at one fine step with python-control; returns ``(t2, x_c2)``.

    Parameters
    ----------
    K : float
        Proportional gain.
    n : int
        ``T2/T1``.
    ticks : int
        T1 ticks to simulate.
    h : float
        Fine step in s; must divide T1 and the transport delay.
    """
    T1, d = float(params.T1), float(params.ALTER_DELAY)
    s1, sd = round(T1 / h), round(d / h)
    if abs(s1 * h - T1) > 1e-12 or abs(sd * h - d) > 1e-12:
        raise ValueError(f"h = {h} s does not divide T1 and the delay")
    s2 = n * s1
    arm = control.c2d(control.ss(models.G_arm()), h, "zoh")
    # the PC's output at step i is held from step i, so one fine step of the delay is
    # the nonlinear block's own update lag
    delay = control.ss(control.tf([1.0], [1.0] + [0.0] * (sd - 1), h))

    def update(t, x, u, p):
        i, dest, cmd, pending = x
        x_o, x_c = u
        if int(round(i)) % s1 == 0:
            if int(round(i)) % s2 == 0:
                cmd = K * pending
                pending = x_o - x_c
            dest = dest + cmd
        return [i + 1, dest, cmd, pending]

    def output(t, x, u, p):
        return [x[1]]

    logic = control.nlsys(update, output, inputs=["x_o", "x_c"], outputs=["dest"],
                          states=4, dt=h, name="logic")
    arm = control.ss(arm.A, arm.B, arm.C, arm.D, dt=h, inputs=["r"], outputs=["x_c"], name="arm")
    delay = control.ss(delay.A, delay.B, delay.C, delay.D, dt=h, inputs=["dest"], outputs=["r"], name="delay")
    loop = control.interconnect([logic, delay, arm], inputs=["x_o"], outputs=["x_c"])
    steps = ticks * s1
    t = np.arange(steps) * h
    resp = control.input_output_response(loop, t, np.ones_like(t))
    x_c = np.asarray(resp.outputs).ravel()
    return t[::s2], x_c[::s2]


@benchmark("sim")
def bench_sim() -> list[Measurement]:
    """One 28 s run vs python-control; batch throughput for 10,000 sets."""
    out = []
    labkit_time = best_time(lambda: sim.simulate(1.0, K, n=N, duration=TICKS * params.T1), repeat=20)
    ref = {}

    def peer():
        ref["t2"], ref["x_c2"] = python_control_loop()

    peer_time = best_time(peer, repeat=1)
    ours = sim.simulate(1.0, K, n=N, duration=TICKS * params.T1)
    agree = float(np.max(np.abs(ours.x_c2[: ref["x_c2"].size] - ref["x_c2"])))
    out.append(Measurement("labkit: one 28 s multirate run (1,000 T1 ticks)", labkit_time * 1e3, "ms"))
    out.append(Measurement(f"python-control, fixed step {H * 1e3:g} ms, same loop", peer_time, "s"))
    ratio = peer_time / labkit_time
    out.append(Measurement("speed-up over python-control", ratio, "x", ">= 1000 x", ratio >= 1000))
    out.append(Measurement("largest T2-sample difference between the two", agree, "m"))

    if importlib.util.find_spec("bdsim") is not None:  # optional second peer, not a dependency
        from labkit.bench.bdsim_peer import bdsim_loop

        bd = {}

        def bd_peer():
            bd["t2"], bd["x_c2"] = bdsim_loop(K, N, TICKS)

        bd_time = best_time(bd_peer, repeat=1)
        bd_agree = float(np.max(np.abs(ours.x_c2[: bd["x_c2"].size] - bd["x_c2"])))
        out.append(Measurement("bdsim, same loop", bd_time, "s"))
        out.append(Measurement("speed-up over bdsim", bd_time / labkit_time, "x"))
        out.append(Measurement("largest T2-sample difference to bdsim", bd_agree, "m"))
    else:
        out.append(Measurement.note("bdsim is not installed: its peer is skipped (pip install bdsim adds it)"))

    gains = np.linspace(0.01, 0.1, 10_000)
    batch_time = best_time(lambda: simulate_batch(1.0, gains, n=N, duration=TICKS * params.T1), repeat=3)
    rate = gains.size * TICKS / batch_time
    out.append(Measurement("batch: 10,000 parameter sets x 1,000 ticks", batch_time, "s"))
    # each T2 step of the batch is an exact lifted map over n ticks, so a set advances
    # n T1 ticks per step; the T2-step rate is printed too
    out.append(Measurement("batch throughput (simulated T1 ticks x sets per s)", rate, "T1-steps/s", ">= 2e8", rate >= 2e8))
    out.append(Measurement("  the same in T2 steps x sets per s", rate / N, "T2-steps/s"))
    return out
