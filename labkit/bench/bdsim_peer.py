"""The Fig. 3 loop built in bdsim (Corke's block-diagram simulator), the optional second
peer of ``python -m labkit bench sim``. bdsim is not a labkit dependency; this module is
imported only when it is installed.

bdsim has several clocks but no delay block, so the 37.5 ms transport delay is built
from its clocks: the destination is sampled by a clock offset by the 9.5 ms fraction of
the delay and held through one more sample of the same clock (one T1). What its
clocks do, as used here (bdsim 1.4): a clock with period ``T`` and ``offset`` fires at
``offset + k·T`` for ``k >= 1``; at an event every ZOH block samples its input as it was
before the event and holds it until the next one, so two ZOHs in a row are one period
of delay. Hence the whole time line is shifted by one T2: the loop's t = 0 is bdsim's
t = T2, when the vision clock first fires. The PC's clock fires 0.1 ms after the vision
clock so that it adds the command the vision level has just updated (events of two
clocks at the same instant have no stated order); the servo clock is not shifted, so
the arm sees its destinations at exactly the model's instants.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np

from labkit import params

#: s: lag of the PC's clock behind the vision clock (see the module docstring); it only
#: needs to be positive and well below the 9.5 ms before the servos sample.
PC_CLOCK_LAG = 1e-4


def bdsim_loop(K: float, n: int, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """P control of a unit step through the Fig. 3 loop in bdsim; returns ``(t2, x_c2)``.

    Parameters
    ----------
    K : float
        Proportional gain.
    n : int
        ``T2/T1``.
    ticks : int
        T1 ticks to simulate.

    Returns
    -------
    t2, x_c2 : ndarray
        T2 instants of the loop (s, from 0) and the camera position there (m).
    """
    import bdsim

    T1, d = float(params.T1), float(params.ALTER_DELAY)
    tau1, tau2 = float(params.TAU1), float(params.TAU2)
    T2, eps = n * T1, d - T1
    with contextlib.redirect_stdout(io.StringIO()):
        s = bdsim.BDSim(animation=False, graphics=False, progress=False)
        bd = s.blockdiagram()
        vision = bd.clock(T2, offset=0.0)
        pc = bd.clock(T1, offset=PC_CLOCK_LAG)
        servo = bd.clock(T1, offset=eps)
        x_o = bd.CONSTANT(1.0)  # the unit step, already there when the loop starts
        arm = bd.LTI_SISO(1, [tau1 * tau2, tau1 + tau2, 1])
        rel = bd.SUM("+-")
        grab, processed = bd.ZOH(vision), bd.ZOH(vision)  # grab, then one T2 of processing
        gain = bd.GAIN(K)
        total, dest = bd.SUM("++"), bd.ZOH(pc)  # the PC's integrator
        taken, held = bd.ZOH(servo), bd.ZOH(servo)  # 9.5 ms, then one more T1
        bd.connect(x_o, rel[0])
        bd.connect(arm, rel[1])
        bd.connect(rel, grab)
        bd.connect(grab, processed)
        bd.connect(processed, gain)
        bd.connect(gain, total[0])
        bd.connect(dest, total[1])
        bd.connect(total, dest)
        bd.connect(dest, taken)
        bd.connect(taken, held)
        bd.connect(held, arm)
        bd.compile()
        out = s.run(bd, T=T2 + ticks * T1, solver_args=dict(rtol=1e-10, atol=1e-12))
    grabbed = np.asarray(out.clock0.X)[:, 0]  # x_o - x_c at each grab
    J = -(-ticks // n)
    x_c2 = 1.0 - grabbed[:J]
    return np.arange(x_c2.size) * T2, x_c2
