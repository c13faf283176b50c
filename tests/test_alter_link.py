"""The driver and the emulator, one suite over two transports: in-process (virtual clock) and a pty in real time.

On the pty the emulator serves from a thread of its own (:class:`EmulatorServer`) and
the driver runs on the T1 clock through :class:`SerialLink`, so these runs take real
time: they are kept to a few hundred cycles.
"""

import contextlib

import control
import numpy as np
import pytest

from labkit.alter import emulator as em
from labkit.alter.arm import MISSED, AlterFault
from labkit.alter.driver import AlterDriver, InProcessLink
from labkit.alter.limits import REJECTED, STOPPING, Limits
from labkit.alter.serial_link import SerialLink
from labkit.alter.server import EmulatorServer
from labkit.models import AlterLowLevel

T1 = 0.028
LIMITS = Limits(max_speed=0.2, max_accel=2.0, lower=[-0.2] * 6, upper=[0.2] * 6)
STEP, DSTEP = 0.2 * T1, 2.0 * T1 ** 2
TRANSPORTS = ["in-process", "pty"]


@pytest.fixture
def rig(request):
    """``rig(transport, **emulator_options) -> (emulator, driver)``; everything is closed afterwards."""
    opened = []

    def make(transport, max_missed=5, **options):
        e = em.Emulator(**options)
        if transport == "in-process":
            link = InProcessLink(e)
        else:
            server = EmulatorServer(e, transport=transport).start()
            opened.append(server)
            link = SerialLink(server.url)
        d = AlterDriver(link, limits=LIMITS, max_missed=max_missed)
        opened.append(d)
        return e, d

    yield make
    for thing in reversed(opened):
        thing.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_run_follows_the_model_and_leaves_alter(rig, transport):
    e, d = rig(transport)
    u = 1e-4 * np.sin(np.arange(80) / 8)
    with d:
        assert e.state == em.ALTER and d.source == "emulator"
        assert np.array_equal(d.start_position, np.zeros(6))
        cycles = [d.step([uk, 0, 0, 0, 0, 0]) for uk in u]
    assert e.state == em.IDLE and not d.running
    # the independent reference: python-control's response of the same discrete model
    y = control.forced_response(AlterLowLevel().discrete(), T=np.arange(81) * T1, U=np.append(u, 0)).outputs
    acked = [k for k, c in enumerate(cycles) if not c.flags & MISSED]
    assert len(acked) >= 0.95 * len(cycles)  # a busy machine may delay an acknowledgement past its tick
    for k in acked:
        assert cycles[k].position[0] == pytest.approx(y[k + 1], abs=1e-15)
    assert [c.seq for c in cycles] == list(range(cycles[0].seq, cycles[0].seq + 80))
    assert np.all(np.diff([c.t for c in cycles]) > 0)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_an_exception_ramps_to_zero_within_the_limits_and_leaves_alter(rig, transport):
    e, d = rig(transport)
    seen = []
    d.observers.append(seen.append)
    with pytest.raises(ZeroDivisionError):
        with d:
            for _ in range(15):
                d.step([STEP] + [0.0] * 5)
            1 / 0
    assert e.state == em.IDLE and not d.running
    sent = np.array([c.sent[0] for c in seen])
    assert len(sent) == len(e.applied) == 15 + int(np.ceil(STEP / DSTEP)) - 1  # the last step, to zero, is not sent
    assert sent[14] == pytest.approx(STEP) and np.all(np.abs(np.diff(sent)) <= DSTEP + 1e-15)
    assert abs(sent[-1]) <= DSTEP and np.all(np.diff(sent[14:]) < 0)  # the ramp goes down to within one step
    assert e.destination[0] == pytest.approx(sent.sum(), abs=1e-12)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_with_faults_at_20_percent_every_correction_is_applied_once_in_order(rig, transport):
    faults = em.Faults(drop=0.2, duplicate=0.2, corrupt=0.2, delay=0.2)
    e, d = rig(transport, max_missed=10**6, faults=faults, rng=np.random.default_rng(3))
    rng = np.random.default_rng(11)
    seqs, total = [], 0.0
    cycles = 2000 if transport == "in-process" else 200
    with d:
        for _ in range(cycles):
            c = d.step([float(rng.normal(0, 1e-4))] + [0.0] * 5)
            seqs.append(c.seq)
            total += c.sent[0]
    assert e.applied[:cycles] == [s % 256 for s in seqs] and len(e.applied) == d.counters["sent"]
    assert e.destination[0] == pytest.approx(total, abs=1e-12)
    c = d.counters
    assert c["missing"] > 0 and c["duplicate"] > 0 and c["bad_frames"] > 0 and c["acked"] <= c["sent"]


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_command_that_is_not_finite_is_never_sent(rig, transport):
    e, d = rig(transport)
    with d:
        for bad in ([np.nan] * 6, [np.inf] + [0.0] * 5, [1e308] * 6, "0.001"):
            c = d.step(bad)
            assert (c.flags & REJECTED) or np.all(np.abs(c.sent) <= STEP)
    assert np.all(np.abs(e.destination) <= 0.2)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_restarted_controller_is_a_fault_that_only_rearm_clears(rig, transport):
    e, d = rig(transport, faults=em.Faults(restart=0.05), rng=np.random.default_rng(2))
    d.start()
    with pytest.raises(AlterFault, match="ALTER"):
        for _ in range(400):
            d.step([1e-5] + [0.0] * 5)
    assert e.restarts >= 1 and "restarted" in d.fault
    with pytest.raises(AlterFault, match="rearm"):
        d.start()
    d.stop()
    d.rearm()
    e.faults = em.Faults()  # the controller behaves again
    with d:
        assert d.running and d.step(np.zeros(6)).flags & MISSED == 0


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_stalled_controller_starts_a_controlled_stop(rig, transport):
    faults = em.Faults(stall=0.03, stall_cycles=12)
    e, d = rig(transport, faults=faults, rng=np.random.default_rng(5))
    with d:
        flags = [d.step([STEP / 4] + [0.0] * 5).flags for _ in range(200)]
        assert d.limiter.stopping and "missing in a row" in d.limiter.reason
    first = next(k for k, f in enumerate(flags) if f & STOPPING)
    assert all(f & MISSED for f in flags[first - 5:first])
    assert e.state == em.IDLE


@contextlib.contextmanager
def over_tcp(**server_options):
    """(emulator, server, driver) over a localhost TCP link; all closed afterwards."""
    e = em.Emulator()
    server = EmulatorServer(e, transport="tcp", **server_options).start()
    d = AlterDriver(SerialLink(server.url), limits=LIMITS)
    try:
        yield e, server, d
    finally:
        d.close()
        server.close()


def test_a_disconnect_is_a_fault_and_the_driver_stops_sending():
    with over_tcp() as (e, server, d):
        d.start()
        for _ in range(10):
            d.step([1e-5] + [0.0] * 5)
        server.close()  # the controller's side goes away
        with pytest.raises(AlterFault, match="link failed"):
            for _ in range(50):
                d.step([1e-5] + [0.0] * 5)
        assert not d.running
        with pytest.raises(AlterFault):
            d.step(np.zeros(6))


def test_the_tcp_server_listens_on_localhost_only_by_default():
    server = EmulatorServer(em.Emulator(), transport="tcp")
    try:
        assert server.url.startswith("socket://127.0.0.1:")
    finally:
        server.close()


def test_a_second_driver_cannot_open_the_same_pty():
    server = EmulatorServer(em.Emulator()).start()
    try:
        first = SerialLink(server.url)
        try:
            with pytest.raises(OSError):
                SerialLink(server.url)
        finally:
            first.close()
    finally:
        server.close()


def test_answers_with_latency_jitter_still_arrive_within_their_tick():
    with over_tcp(jitter=0.008, rng=np.random.default_rng(4)) as (e, server, d):
        with d:
            flags = [d.step([1e-5] + [0.0] * 5).flags for _ in range(60)]
        assert sum(bool(f & MISSED) for f in flags) <= 3 and e.state == em.IDLE


def test_a_connection_cut_by_the_controller_is_a_fault():
    with over_tcp(disconnect=0.05, rng=np.random.default_rng(1)) as (e, server, d):
        with pytest.raises(AlterFault, match="link failed"):
            with d:
                for _ in range(300):
                    d.step([1e-5] + [0.0] * 5)
        assert server.disconnects >= 1 and not d.running and "link failed" in d.fault
