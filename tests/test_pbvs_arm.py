"""The 6-DOF loop on an arm: on the model it is the simulation at the ticks, on the
emulator with the PUMA 560 behind its axes the same, and a correction the arm refuses
stops the run safely, with the reason."""

import numpy as np
import pytest

from arms_for_tests import interrupted_as_it_starts
from labkit import geometry, pbvs, pbvs_arm, vision
from labkit.alter.arm import ModelArm, open_arm
from labkit.alter.driver import AlterDriver, InProcessLink
from labkit.alter.emulator import Emulator
from labkit.alter.limits import Limits
from labkit.kinematics import Puma560

HD = vision.target_pose(0.5)
START = geometry.from_pose_vector([0.01, -0.01, 0.02, 0.03, -0.02, 0.05]) @ HD
WIDE = Limits(max_speed=10.0, max_accel=1e3, lower=[-1] * 6, upper=[1] * 6)


@pytest.mark.parametrize("kind", ["model", "emulator"])
def test_on_an_arm_the_loop_is_the_simulation_at_the_ticks(kind):
    arm = ModelArm(limits=WIDE) if kind == "model" else open_arm(arm=Puma560(), limits=WIDE)
    run = pbvs_arm.run(arm, START, HD, 0.05, n=5, cycles=150)
    ref = pbvs.simulate(START, HD, 0.05, n=5, duration=151 * 0.028, kinematics_check=False)
    assert run.source == ("simulation" if kind == "model" else "emulator")
    assert run.stop_reason is None
    np.testing.assert_allclose(run.position, ref.axes1[1:151], atol=1e-12)
    np.testing.assert_allclose(run.error, ref.error[:30], atol=1e-12)


def test_a_correction_the_emulated_arm_refuses_stops_the_run_with_the_reason():
    q = Puma560().ready.copy()
    q[4] = np.radians(8.0)  # the wrist 8 degrees from its singularity
    reasons = []
    for sign in (1, -1):
        arm = AlterDriver(InProcessLink(Emulator(arm=Puma560(), joints=q)), limits=WIDE)
        start = geometry.from_pose_vector([0, 0, 0, 0, sign * 0.3, 0]) @ HD
        run = pbvs_arm.run(arm, start, HD, 0.05, n=5, cycles=100, world_H_gripper0=Puma560().forward(q))
        reasons.append(run.stop_reason)
        assert not arm.running  # stopped on the way out
    refused = [r for r in reasons if r and "refused" in r]
    assert refused and "wrist singularity" in refused[0]


def test_bad_arguments_are_refused_before_the_arm_moves():
    arm = ModelArm(limits=WIDE)
    with pytest.raises(TypeError, match="arm must be"):
        pbvs_arm.run("arm", START, HD, 0.05)
    with pytest.raises(ValueError, match="cycles must be"):
        pbvs_arm.run(arm, START, HD, 0.05, cycles=0)
    with pytest.raises(TypeError, match="progress must be callable"):
        pbvs_arm.run(arm, START, HD, 0.05, progress=3)
    assert not arm.running and arm.counters["sent"] == 0


def test_an_interrupt_taken_as_the_arm_starts_still_stops_it():
    arm = interrupted_as_it_starts(open_arm(limits=WIDE))
    with pytest.raises(KeyboardInterrupt):
        pbvs_arm.run(arm, START, HD, 0.05, n=5, cycles=50)
    assert not arm.running
