"""labkit.alter.emulator: the VAL-II side answers in the protocol, moves as the low-level model says,
never applies a correction twice or out of order, and injects its faults seeded."""

import control
import numpy as np
import pytest

from labkit.alter import emulator as em
from labkit.alter import protocol as p
from labkit.models import AlterLowLevel

T1 = 0.028


def answers(raw: bytes):
    return [(f.seq, p.unpack(f)) for f in p.Parser().feed(raw)]


def started(**kwargs):
    e = em.Emulator(**kwargs)
    assert [m for _, m in answers(e.exchange(p.pack(p.Start(T1), 0)))] == [p.Status(em.ALTER, em.EMULATED)]
    return e


def test_start_stop_and_refusals():
    e = em.Emulator()
    (_, nak), = answers(e.exchange(p.pack(p.Correction([0.001] + [0.0] * 5), 1)))
    assert nak == p.Nak(1, em.NOT_IN_ALTER) and e.applied == []
    (_, nak), = answers(e.exchange(p.pack(p.Start(0.04), 2)))
    assert nak == p.Nak(2, em.BAD_PERIOD) and e.state == em.IDLE
    e = started()
    (_, status), = answers(e.exchange(p.pack(p.Stop(), 9)))
    assert status == p.Status(em.IDLE, em.EMULATED) and e.state == em.IDLE


def test_the_acknowledged_positions_are_the_low_level_model_s_response():
    # the independent reference: python-control's response of the same discrete model
    rng = np.random.default_rng(4)
    u = rng.normal(0, 1e-3, 120)
    e = started()
    reported = []
    for k, uk in enumerate(u):
        (_, ack), = answers(e.exchange(p.pack(p.Correction([uk, 0, 0, 0, 0, -uk]), (k + 1) % 256)))
        assert ack.acked == (k + 1) % 256
        reported.append(ack.position)
    reported = np.array(reported)
    sys = AlterLowLevel().discrete()
    y = control.forced_response(sys, T=np.arange(len(u) + 1) * T1, U=np.append(u, 0.0)).outputs
    assert np.max(np.abs(reported[:, 0] - y[1:])) < 1e-15
    assert np.allclose(reported[:, 5], -reported[:, 0], atol=1e-16) and not reported[:, 1:5].any()
    assert np.isclose(e.destination[0], u.sum())


def test_a_retransmission_is_acknowledged_but_not_applied_again_and_an_old_one_is_refused():
    e = started()
    c = p.pack(p.Correction([0.002] + [0.0] * 5), 10)
    e.exchange(c)
    (_, again), = answers(e.exchange(c))
    assert again.acked == 10 and e.applied == [10] and e.destination[0] == 0.002
    (_, old), = answers(e.exchange(p.pack(p.Correction([0.5] + [0.0] * 5), 9)))
    assert old == p.Nak(9, em.OUT_OF_ORDER) and e.destination[0] == 0.002
    # two new ones in one cycle: the newest is applied, the other is said to be replaced
    got = answers(e.exchange(p.pack(p.Correction([0.1] + [0.0] * 5), 11) + p.pack(p.Correction([0.2] + [0.0] * 5), 12)))
    assert [m for _, m in got][0] == p.Nak(11, em.SUPERSEDED) and got[-1][1].acked == 12
    assert e.applied == [10, 12] and e.destination[0] == pytest.approx(0.202)
    # sequence numbers wrap: 255 then 0 is forward
    e = started()
    e.exchange(p.pack(p.Correction([0.001] + [0.0] * 5), 255))
    e.exchange(p.pack(p.Correction([0.001] + [0.0] * 5), 0))
    assert e.applied == [255, 0]


def test_the_controller_s_speed_limit_clips_a_correction():
    e = started(speed_limit=0.1)  # 0.1 m/s = 2.8 mm per tick
    e.exchange(p.pack(p.Correction([0.01, -0.01, 0.001, 0, 0, 0]), 1))
    assert np.allclose(e.destination[:3], [0.0028, -0.0028, 0.001])


def test_the_encoder_quantum_and_noise_are_in_the_reported_position_only():
    e = started(quantum=1e-5, noise=2e-6, rng=np.random.default_rng(0))
    for k in range(30):
        (_, ack), = answers(e.exchange(p.pack(p.Correction([1e-4] + [0.0] * 5), k + 1)))
        q = np.asarray(ack.position) / 1e-5
        assert np.allclose(q, np.round(q), atol=1e-6)
    assert not np.allclose(e.position[0] / 1e-5, np.round(e.position[0] / 1e-5))  # the truth is not quantised


def test_with_every_fault_at_20_percent_nothing_is_applied_twice_or_out_of_order():
    rng = np.random.default_rng(3)
    e = started(faults=em.Faults(drop=0.2, duplicate=0.2, corrupt=0.2, delay=0.2), rng=np.random.default_rng(7))
    parser, acked, sent = p.Parser(), [], {}
    for k in range(1, 2001):
        seq = k % 256
        delta = [float(rng.normal(0, 1e-4))] + [0.0] * 5
        sent[k] = delta[0]
        frames = p.pack(p.Correction(delta), seq)
        if rng.random() < 0.2:
            frames += p.pack(p.Correction(delta), seq)  # the PC retransmits too
        for f in parser.feed(e.exchange(frames)):
            m = p.unpack(f)
            if isinstance(m, p.Ack):
                acked.append(m.acked)
    # every correction applied once, in order; the sum is what was applied
    assert e.applied == [k % 256 for k in range(1, 2001)]
    assert e.destination[0] == pytest.approx(sum(sent.values()), abs=1e-12)
    for _ in range(60):
        e.exchange()
    assert e.position[0] == pytest.approx(e.destination[0], abs=1e-12)
    # the faults happened: some acks lost or corrupted, some twice, some late
    assert parser.bad_frames > 0 and len(acked) != 2000


def test_the_faults_are_seeded():
    def run(seed):
        e = started(faults=em.Faults(drop=0.3, corrupt=0.3), rng=np.random.default_rng(seed))
        return b"".join(e.exchange(p.pack(p.Correction([1e-4] + [0.0] * 5), k)) for k in range(1, 50))
    assert run(5) == run(5) != run(6)


@pytest.mark.parametrize("make, exc, match", [
    (lambda: em.Emulator("paper"), TypeError, "low_level must be"),
    (lambda: em.Emulator(speed_limit=-1.0), ValueError, "speed_limit must be > 0 m/s"),
    (lambda: em.Emulator(quantum="1e-5"), TypeError, "quantum must be a number in m"),
    (lambda: em.Emulator(noise=1e-6), TypeError, "need rng"),
    (lambda: em.Emulator(faults=em.Faults(drop=0.1)), TypeError, "need rng"),
    (lambda: em.Emulator(faults=0.1), TypeError, "faults must be"),
    (lambda: em.Faults(drop=1.5), ValueError, "drop must be <= 1"),
    (lambda: em.Emulator().exchange("text"), TypeError, "data must be bytes"),
])
def test_bad_arguments(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_a_robot_with_other_true_parameters_moves_as_its_own_model():
    low = em.true_low_level(np.random.default_rng(8), 0.2)
    nominal = AlterLowLevel()
    for name in ("delay", "tau1", "tau2"):
        assert abs(getattr(low, name) / getattr(nominal, name) - 1) <= 0.2
    assert low != nominal and low == em.true_low_level(np.random.default_rng(8), 0.2)  # seeded
    e = em.Emulator(low)
    e.exchange(p.pack(p.Start(T1), 0))
    u = np.random.default_rng(1).normal(0, 1e-3, 60)
    x = [answers(e.exchange(p.pack(p.Correction([uk] + [0.0] * 5), k + 1)))[-1][1].position[0]
         for k, uk in enumerate(u)]
    y = control.forced_response(low.discrete(), T=np.arange(61) * T1, U=np.append(u, 0)).outputs
    assert np.max(np.abs(np.array(x) - y[1:])) < 1e-15
    assert e.describe()["delay"] == low.delay and e.describe()["faults"]["drop"] == 0.0


# --- with the PUMA 560 behind the axes ---------------------------------------------------------

from labkit import geometry  # noqa: E402
from labkit.kinematics import Puma560, world_axes_pose, world_axes_step  # noqa: E402

ARM = Puma560()


def settled(e, cycles=60):
    """Cycles with no correction, until the arm is at its destination (the low level's delay and lags)."""
    for _ in range(cycles):
        e.exchange()
    return ARM.forward(e.joints)  # the pose of the joints the emulator reports


def arm_started(joints=None):
    e = started(arm=ARM, joints=joints)
    return e, e.gripper_pose()


def towards(q0, joint, degrees):
    """The correction, on the world-mode axes at q0, that turns one joint by ``degrees``."""
    q1 = np.array(q0, float)
    q1[joint] += np.radians(degrees)
    H0 = ARM.forward(q0)
    return world_axes_step(ARM.forward(q1) @ geometry.inverse(H0), H0)


def test_a_translation_moves_the_gripper_by_exactly_it():
    e, H0 = arm_started()
    assert np.allclose(H0, ARM.forward(ARM.ready)) and np.allclose(e.joints, ARM.ready)
    delta = [0.012, -0.007, 0.02, 0.0, 0.0, 0.0]
    (_, ack), = answers(e.exchange(p.pack(p.Correction(delta), 1)))
    assert ack.acked == 1
    H = settled(e)
    assert np.max(np.abs(H[:3, 3] - H0[:3, 3] - delta[:3])) < 1e-6
    assert np.max(np.abs(H[:3, :3] - H0[:3, :3])) < 1e-6
    assert np.max(np.abs(e.gripper_pose() - H)) < 1e-6


def test_a_rotation_turns_the_gripper_about_its_own_origin():
    e, H0 = arm_started()
    turn = np.array([0.04, -0.03, 0.05])
    e.exchange(p.pack(p.Correction([0.0, 0.0, 0.0, *turn]), 1))
    H = settled(e)
    assert np.max(np.abs(H[:3, 3] - H0[:3, 3])) < 1e-6  # the origin stays
    want = geometry.from_pose_vector([0, 0, 0, *turn])[:3, :3] @ H0[:3, :3]  # about W-parallel axes
    assert np.max(np.abs(H[:3, :3] - want)) < 1e-6


def test_a_correction_towards_the_wrist_singularity_is_refused_and_the_arm_holds():
    q0 = ARM.ready.copy()
    q0[4] = np.radians(8.0)
    e, H0 = arm_started(q0)
    step = towards(q0, 4, -2.0)  # joint 5 from 8 deg to 6, then to 4
    e.exchange(p.pack(p.Correction(step), 1))
    (_, nak), = answers(e.exchange(p.pack(p.Correction(step), 2)))
    assert nak == p.Nak(2, em.KINEMATICS)
    (seq, why), = e.refused
    assert seq == 2 and why.startswith("joint 5 would be at 4.00 deg, within 5 deg of the wrist singularity")
    assert e.applied == [1] and np.allclose(e.destination, step) and np.allclose(e.offset, step)
    H = settled(e)
    assert np.degrees(e.joints[4]) == pytest.approx(6.0, abs=1e-4)
    assert np.max(np.abs(H - world_axes_pose(H0, step))) < 1e-6  # held at the destination it had


@pytest.mark.parametrize("joint, start, turn, reason", [
    (0, 159.0, 2.0, "joint 1 would be at 161.0 deg, beyond its limits -160 to 160 deg"),
    # the toolbox's solver gives 267 deg as -93, within the limits: a turn in one cycle, if taken
    (5, 265.0, 2.0, "joint 6 would be at 267.0 deg, beyond its limits -266 to 266 deg"),
    (4, 99.0, 2.0, "joint 5 would be at 101.0 deg, beyond its limits -100 to 100 deg"),
])
def test_a_correction_across_a_joint_limit_is_refused(joint, start, turn, reason):
    q0 = ARM.ready.copy()
    q0[joint] = np.radians(start)
    e, H0 = arm_started(q0)
    (_, nak), = answers(e.exchange(p.pack(p.Correction(towards(q0, joint, turn)), 1)))
    assert nak == p.Nak(1, em.KINEMATICS) and e.refused == [(1, reason)]
    assert e.applied == [] and not e.destination.any()
    assert np.allclose(e.joints, q0) and np.max(np.abs(settled(e) - H0)) < 1e-6
    # a correction the arm can take is applied after it
    (_, ack), = answers(e.exchange(p.pack(p.Correction(towards(q0, joint, -turn)), 2)))
    assert ack.acked == 2 and e.applied == [2]


def test_a_correction_out_of_reach_is_refused():
    e, _ = arm_started()
    (_, nak), = answers(e.exchange(p.pack(p.Correction([1.0, 0, 0, 0, 0, 0]), 1)))
    assert nak == p.Nak(1, em.KINEMATICS) and "out of the arm's reach" in e.refused[0][1]


def test_the_arm_and_its_start_are_in_the_description():
    import json

    q0 = ARM.ready + np.radians([10, 0, 0, 0, 0, 0])
    e = em.Emulator(arm=ARM, joints=q0)
    d = json.loads(json.dumps(e.describe()))
    assert "PUMA 560" in d["arm"] and np.allclose(d["joints"], q0)
    assert "arm" not in em.Emulator().describe() and em.Emulator().joints is None


@pytest.mark.parametrize("make, exc, match", [
    (lambda: em.Emulator(arm="puma560"), TypeError, "arm must be a labkit.kinematics.Puma560, got str"),
    (lambda: em.Emulator(joints=[0.0] * 6), ValueError, r"joints, rad, need an arm"),
    (lambda: em.Emulator(arm=ARM, joints=[0.0] * 5), ValueError, r"joints must hold 6 values \(rad\)"),
    (lambda: em.Emulator(arm=ARM, joints="ready"), TypeError, r"joints must hold numbers"),
    (lambda: em.Emulator(arm=ARM, joints=[0.0] * 6), ValueError,
     r"joints must be a configuration the arm may take, rad; got \[0.0.*joint 5 would be at 0.00 deg"),
    (lambda: em.Emulator().gripper_pose(), ValueError, "the emulator has no arm"),
])
def test_bad_arm_arguments(make, exc, match):
    with pytest.raises(exc, match=match):
        make()
