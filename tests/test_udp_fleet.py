"""The host side of the UDP link against the emulator, on loopback."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest

from smores_cli.core.errors import ExecutionError, InputError
from smores_cli.core.geometry import Face
from smores_cli.core.model import connection_key
from smores_cli.execution.link import protocol
from smores_cli.execution.link.emulator import Emulator
from smores_cli.execution.link.udp_fleet import (
    FALSE_ALARM,
    MAX_SILENCE,
    MIN_SILENCE,
    MIN_START_WAIT,
    REPORT_PERIOD,
    STOP_BURST,
    UdpFleet,
    measured_loss,
    silence_limit,
)

DT = 1 / 40
FACING = {1: (0.0, 0.0, 0.0), 2: (0.082, 0.002, math.pi), "H0": (0.0, 0.5, 0.0)}
KEY = b"udp fleet test key"


def steps(fleet, seconds):
    for _ in range(round(seconds / DT)):
        fleet.step(DT)


def wait_until(predicate, seconds=10.0):
    """Poll ``predicate`` (a hang guard of ``seconds``, not a timing check)."""
    until = time.monotonic() + seconds
    while not predicate():
        if time.monotonic() > until:
            return False
        time.sleep(0.005)
    return True


def wait_for(fleet, predicate, seconds):
    until = time.monotonic() + seconds
    while time.monotonic() < until:
        fleet.step(DT)
        if predicate():
            return True
    return False


@pytest.fixture
def emulator(request):
    kw = getattr(request, "param", {})
    emu = Emulator(kw.pop("poses", FACING), helpers=["H0"], **kw)
    emu.start()
    yield emu
    emu.stop()


def test_mocap_for_every_module(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        assert fleet.ids() == [1, 2, "H0"]
        before = fleet.time()
        assert before >= 0.0
        steps(fleet, 0.1)
        seen = fleet.mocap()
        assert set(seen) == {1, 2, "H0"}
        for m, (x, y, th) in FACING.items():
            s = seen[m]
            assert s.module == m and (s.x, s.y) == pytest.approx((x, y)) and math.cos(s.theta - th) > 0.9999
            assert before <= s.t <= fleet.time()  # host time of arrival (the stream goes on while we step)
        assert set(fleet.states()) == {1, 2, "H0"} and fleet.states()[1].battery > 0
        assert fleet.connections() == set()
        assert fleet.stats["accepted"] > 10 and not fleet.stats["dropped"]


def test_step_keeps_time(emulator):
    """Steps end on a fixed schedule: never early, and a slow control step does not stretch it."""
    with UdpFleet(emulator.fleet_doc) as fleet:
        t0 = fleet._last_end
        steps(fleet, 0.5)
        assert fleet._last_end == pytest.approx(t0 + 0.5) and time.monotonic() >= t0 + 0.5
        time.sleep(0.01)  # a slow control step
        steps(fleet, 0.25)
        assert fleet._last_end == pytest.approx(t0 + 0.75) and time.monotonic() >= t0 + 0.75
        before = time.monotonic() - t0
        assert before <= fleet.time() <= time.monotonic() - t0  # fleet time is wall time since start()


def test_drive_moves_a_module(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        fleet.drive(1, -0.1, 0.0)
        fleet.drive("H0", 0.0, 1.0)
        steps(fleet, 0.5)
        fleet.drive(1, 0.0, 0.0)
        fleet.drive("H0", 0.0, 0.0)
        steps(fleet, 0.1)
        seen = fleet.mocap()
        assert -0.08 < seen[1].x < -0.02 and abs(seen[1].y) < 1e-9  # 0.5 s at 0.1 m/s back, the watchdog's lag
        assert 0.2 < seen["H0"].theta < 0.8
        assert (seen[2].x, seen[2].y) == pytest.approx(FACING[2][:2])
        assert emulator.state()["poses"][1]["x"] == pytest.approx(seen[1].x, abs=1e-3)


def test_long_step_keeps_the_watchdog_fed(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        fleet.drive(1, -0.1, 0.0)
        fleet.step(0.6)  # longer than the module's 250 ms watchdog
        assert emulator.fleet.cmd[1] != (0.0, 0.0)
        fleet.stop()
        time.sleep(0.02)
        assert emulator.fleet.cmd[1] == (0.0, 0.0)


def test_set_connector_connects_facing_modules(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        fleet.set_connector(1, Face.TOP, True)
        key = connection_key(1, Face.TOP, 2, Face.TOP)
        assert wait_for(fleet, lambda: fleet.connections() == {key}, 1.0)
        assert key == (1, Face.TOP, 2, Face.TOP)
        assert not fleet._pending  # acknowledged
        assert fleet.states()[1].energised == {Face.TOP} and fleet.states()[2].connected == {Face.TOP}
        fleet.set_connector(1, Face.TOP, False)
        assert wait_for(fleet, lambda: fleet.connections() == set(), 1.0)
    assert emulator.state()["connections"] == []


@pytest.mark.parametrize("emulator", [{"loss": 0.1, "latency": 0.02, "seed": 3}], indirect=True)
def test_connector_acknowledged_through_loss_and_latency(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        for face, on in [(Face.TOP, True), (Face.LEFT, True), (Face.LEFT, False), (Face.BOTTOM, True)]:
            fleet.set_connector(1, face, on)
            assert wait_for(fleet, lambda: not fleet._pending, 1.0), (face, on)
        steps(fleet, 0.3)  # the connection is in the States and the poses by now
        assert fleet.connections() == {connection_key(1, Face.TOP, 2, Face.TOP)}
        assert fleet.states()[1].energised == {Face.TOP, Face.BOTTOM}
    dropped = emulator.stats["dropped"]
    assert dropped["loss-in"] > 0 and dropped["loss-out"] > 0


def test_silent_module_fails_the_step_then_stop_bursts(emulator):
    fleet = UdpFleet(emulator.fleet_doc)
    try:
        fleet.start()
        fleet.drive(1, -0.05, 0.0)
        steps(fleet, 0.2)
        emulator.silence(2)
        with pytest.raises(ExecutionError, match=r"module 2 stopped answering: no state report for 0\.\d\d s "
                                                 r"\((\d+) reports missed, \d+ % of its datagrams lost\)") as err:
            steps(fleet, 2.0)
        missed = int(err.value.message.split("(")[1].split()[0])
        assert missed * REPORT_PERIOD >= MIN_SILENCE - REPORT_PERIOD  # not before the rule allows
        received = emulator.stats["received"]
        assert emulator.fleet.cmd[1] != (0.0, 0.0)
        fleet.stop()
        assert wait_until(lambda: emulator.stats["received"] - received >= 5 * 3)
        assert emulator.fleet.cmd[1] == (0.0, 0.0)
        assert emulator._modules[1].last_wheel is not None  # stopped by the burst, not by its watchdog
        assert emulator.stats["received"] - received == 5 * 3
        fleet.stop()  # idempotent
    finally:
        fleet.close()
    fleet.stop()  # even closed: never raises


def test_mocap_loss_fails_the_step(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        steps(fleet, 0.1)
        emulator.silence("H0", answers=False, mocap=True)
        with pytest.raises(ExecutionError, match=r"^motion capture lost module H0 for 0\.\d\d s$"):
            steps(fleet, 2.0)


def test_unacknowledged_connector_fails(emulator):
    with UdpFleet(emulator.fleet_doc, ack_timeout=0.2, module_timeout=2.0, min_silence=2.0) as fleet:
        emulator.silence(1)
        fleet.set_connector(1, Face.TOP, True)
        with pytest.raises(ExecutionError, match="module 1 did not acknowledge the command to energise its TOP face"):
            steps(fleet, 1.0)
        emulator.silence(1, False)
        steps(fleet, 0.1)  # reported once, then forgotten


def test_duplicated_reordered_and_garbage_datagrams_are_dropped(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        steps(fleet, 0.1)
        host = ("127.0.0.1", fleet._sock.getsockname()[1])
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            last = fleet._inbox.last_seq("1")
            bogus = protocol.State((0, 0, 0, 0), (Face.TOP,), (Face.TOP,), 7.0, 0)
            duplicate = protocol.encode("1", last, bogus)  # a number module 1 has used already
            for data in (duplicate, duplicate, protocol.encode("1", last - 3, bogus),  # reordered
                         protocol.encode("", fleet._inbox.last_seq(""), protocol.Mocap(
                             (protocol.PoseRecord("2", 9.0, 9.0, 0.0, 0.0),))),
                         b"\x00garbage", protocol.encode("9", 10**6, bogus)):
                raw.sendto(data, host)
            before = fleet.stats["dropped"]
            steps(fleet, 0.2)  # keeps working
        finally:
            raw.close()
        dropped = fleet.stats["dropped"]
        assert dropped["replay"] - before["replay"] == 4
        assert dropped["module"] == 1 and sum(dropped.values()) == 6
        assert fleet.states()[1].connected == frozenset()
        assert fleet.mocap()[2].x == pytest.approx(FACING[2][0])


def test_start_times_out_naming_silent_modules():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))  # nobody answers here
    port = sock.getsockname()[1]
    doc = {"modules": {1: {"host": "127.0.0.1", "port": port}, "b": {"host": "127.0.0.1", "port": port}},
           "mocap": {"host": "127.0.0.1", "port": port}}
    try:
        with pytest.raises(ExecutionError, match="within 0.3 s: no state report from modules 1, b; "
                                                 "no motion capture pose of modules 1, b"), \
                UdpFleet(doc, start_timeout=0.3):
            pass
        wheels = 0
        sock.setblocking(False)
        while True:
            try:
                d = protocol.decode(sock.recv(65535))
            except BlockingIOError:
                break
            wheels += isinstance(d.body, protocol.Wheel) and d.module == "1"
        # it gave up on its own clock: at most one Wheel per command period of the 0.3 s (and the stop burst)
        assert 1 <= wheels <= round(0.3 * 40) + 1 + STOP_BURST[0]
    finally:
        sock.close()


def test_start_names_only_the_missing_module(emulator):
    emulator.silence(2)
    with pytest.raises(ExecutionError, match=r"no state report from module 2$"), \
            UdpFleet(emulator.fleet_doc, start_timeout=0.3):
        pass


@pytest.mark.parametrize("emulator", [{"key": KEY}], indirect=True)
def test_key(emulator):
    with pytest.raises(ExecutionError, match="did not come up"), \
            UdpFleet(emulator.fleet_doc, start_timeout=0.3):  # unsigned: refused
        pass
    with UdpFleet(emulator.fleet_doc, key=KEY) as fleet:
        fleet.drive(1, -0.1, 0.0)
        steps(fleet, 0.3)
        assert fleet.mocap()[1].x < -0.01
    assert emulator.stats["dropped"]["auth"] > 0
    # a restarted host numbers from 1 again: it gets through (within its start timeout) once the old session
    # has been quiet for 2 s (or once its numbers pass the old ones)
    with UdpFleet(emulator.fleet_doc, key=KEY) as fleet:
        steps(fleet, 0.1)
        assert set(fleet.states()) == {1, 2, "H0"}


def test_bad_fleet_documents():
    with pytest.raises(InputError, match="modules"):
        UdpFleet({"modules": {}})
    with pytest.raises(InputError) as err:
        UdpFleet({"modules": {1: {"host": "127.0.0.1", "port": 0}}, "mocap": {"host": "127.0.0.1", "port": 5}})
    assert err.value.field == "modules.1.port"
    with pytest.raises(InputError) as err:
        UdpFleet({"modules": {1: {"host": "127.0.0.1", "port": 4}, "1": {"host": "127.0.0.1", "port": 5}},
                  "mocap": {"host": "127.0.0.1", "port": 6}})
    with pytest.raises(InputError) as err:
        UdpFleet({"modules": {1: {"host": "127.0.0.1", "port": 4}}})
    assert err.value.field == "mocap"


def test_runs_the_executive_loop_shape(emulator):
    """What the executive does each tick: read poses, drive, step; stop in the end."""
    with UdpFleet(emulator.fleet_doc) as fleet:
        for _ in range(20):
            poses = {e: (s.x, s.y, s.theta) for e, s in fleet.mocap().items()}
            for e in fleet.ids():
                fleet.drive(e, 0.05 if e == "H0" else 0.0, 0.0)
            fleet.step(DT)
        fleet.stop()
        steps(fleet, 0.1)
        x = fleet.mocap()["H0"].x
        assert 0.01 < x < 0.04 and np.isfinite(poses["H0"][0])  # 20 steps (0.5 s) at 0.05 m/s


def test_silence_limit_counts_misses_against_the_loss_rate():
    """The liveness rule (docs/protocol.md, "Liveness"): a clean link 0.2 s, a lossy one up to 0.35 s."""
    assert silence_limit(0.0) == silence_limit(0.01) == MIN_SILENCE == 0.2
    assert silence_limit(0.1) == pytest.approx(9 * REPORT_PERIOD)  # 0.1 ** 9 = 1e-9
    assert silence_limit(0.2) == pytest.approx(13 * REPORT_PERIOD)
    assert silence_limit(0.3) == silence_limit(0.9) == silence_limit(1.0) == MAX_SILENCE == 0.35
    for p in np.linspace(0.0, 1.0, 101):
        limit = silence_limit(p)
        assert MIN_SILENCE <= limit <= MAX_SILENCE
        if limit < MAX_SILENCE:  # the cap aside, a live module is taken for dead with chance <= FALSE_ALARM
            assert p ** round(limit / REPORT_PERIOD) <= FALSE_ALARM * (1 + 1e-9)
    assert silence_limit(0.3, 0.1, 2.0) == pytest.approx(18 * REPORT_PERIOD)
    assert silence_limit(0.0, 0.2, 0.1) == 0.1  # the longest silence wins over the shortest


def test_measured_loss_from_sequence_numbers():
    assert measured_loss([]) == 0.5 and measured_loss([7]) == pytest.approx(1 / 3)  # no record: a poor link
    assert measured_loss(list(range(1, 257))) == pytest.approx(1 / 258)
    rng = np.random.default_rng(0)
    arrived = [s for s in range(1, 5001) if rng.random() >= 0.3]
    assert measured_loss(arrived[-256:]) == pytest.approx(0.3, abs=0.06)


def _false_alarms(loss, seconds, rule, seed):
    """Reports every REPORT_PERIOD from a live module through ``loss``; the host checks at 40 Hz (as ``step``
    does): how often ``rule(silence, seqs)`` takes it for dead.  Simulated time, no sockets."""
    rng = np.random.default_rng(seed)
    n = round(seconds / REPORT_PERIOD)
    arrived = np.flatnonzero(rng.random(n) >= loss) + 1  # the sequence numbers that got through
    alarms, heard, j = 0, [], 0
    for k in range(1, n + 1):  # host check k at time k * REPORT_PERIOD + a quarter period
        now = (k + 0.25) * REPORT_PERIOD
        while j < len(arrived) and arrived[j] <= k:
            heard.append(int(arrived[j]))
            j += 1
        if heard and rule(now - heard[-1] * REPORT_PERIOD, heard[-256:]):
            alarms += 1
            heard.clear()  # the run would have stopped here; count on as if it had been restarted
    return alarms


def test_liveness_through_30_percent_loss_has_no_false_alarm():
    """10 simulated runs of 7 modules for 60 s at 30 % loss: the rule never takes a live module for dead (the
    old rule, 0.3 s of silence after answers to commands that are themselves lost 30 % of the time, did)."""
    new = sum(_false_alarms(0.3, 60.0, lambda s, seqs: s > silence_limit(measured_loss(seqs)), seed)
              for seed in range(70))
    old = sum(_false_alarms(1 - 0.7 * 0.7, 60.0, lambda s, seqs: s > 0.3, seed) for seed in range(70))
    assert new == 0 and old > 10


def test_a_dead_module_is_caught_within_the_limit_at_any_loss():
    """Simulated: however lossy the link was, the silence after the last report that fails a module is at most
    MAX_SILENCE (+ one check period): the stop burst goes out within 0.4 s of a module's death."""
    for loss in (0.0, 0.1, 0.3, 0.6):
        rng = np.random.default_rng(1)
        heard = [int(s) for s in np.flatnonzero(rng.random(400) >= loss) + 1]  # 10 s of reports, then death
        silence = 0.0
        while silence <= silence_limit(measured_loss(heard[-256:])):
            silence += REPORT_PERIOD  # the host's 40 Hz checks
        assert silence <= MAX_SILENCE + REPORT_PERIOD


@pytest.mark.parametrize("emulator", [{"loss": 0.3, "latency": 0.02, "seed": 5}], indirect=True)
def test_a_lossy_link_keeps_the_fleet_then_catches_a_dead_module(emulator):
    """30 % of the datagrams lost each way and 20 ms latency: the modules stay alive for the host; the loss is
    measured from the sequence numbers; a module that dies is caught, with the loss in the message."""
    with UdpFleet(emulator.fleet_doc) as fleet:
        fleet.drive(1, -0.02, 0.0)
        steps(fleet, 6.0)
        assert all(0.15 < p < 0.45 for p in fleet.loss().values()), fleet.loss()
        emulator.silence(2)
        with pytest.raises(ExecutionError, match=r"^module 2 stopped answering: .* \d\d % of its datagrams lost\)$"):
            steps(fleet, 5.0)
    assert emulator.stats["dropped"]["loss-out"] > 100


def test_a_module_that_answers_then_falls_silent_fails_the_start_at_once(emulator):
    """Start-up does not wait out its timeout for a fleet that is dying: module 1 answered and fell silent
    (while H0 was never seen by motion capture), so start fails on module 1's silence, not on the timeout."""
    emulator.silence("H0", answers=False, mocap=True)
    fleet = UdpFleet(emulator.fleet_doc, start_timeout=60.0)

    def kill_module_1():
        wait_until(lambda: 1 in fleet._states, 30.0)
        emulator.silence(1)

    thread = threading.Thread(target=kill_module_1)
    thread.start()
    try:
        with pytest.raises(ExecutionError, match=r"^module 1 stopped answering: no state report"):
            fleet.start()
    finally:
        thread.join()
        fleet.stop()
        fleet.close()


def test_start_since_counts_the_timeout_from_the_command_start():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    doc = {"modules": {1: {"host": "127.0.0.1", "port": sock.getsockname()[1]}},
           "mocap": {"host": "127.0.0.1", "port": sock.getsockname()[1]}}
    try:
        fleet = UdpFleet(doc, start_timeout=5.0, start_since=time.monotonic() - 60.0)  # began long ago
        before = time.monotonic()
        with pytest.raises(ExecutionError, match="did not come up within 5 s"):
            fleet.start()  # waits MIN_START_WAIT only, not 5 s more
        fleet.close()
        assert time.monotonic() - before >= MIN_START_WAIT
    finally:
        sock.close()
