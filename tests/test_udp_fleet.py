"""The host side of the UDP link against the emulator, on loopback."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from smores_cli.core.errors import ExecutionError, InputError
from smores_cli.core.geometry import Face
from smores_cli.core.model import connection_key
from smores_cli.execution.link import protocol
from smores_cli.execution.link.emulator import Emulator
from smores_cli.execution.link.udp_fleet import UdpFleet

DT = 1 / 40
FACING = {1: (0.0, 0.0, 0.0), 2: (0.082, 0.002, math.pi), "H0": (0.0, 0.5, 0.0)}
KEY = b"udp fleet test key"


def steps(fleet, seconds):
    for _ in range(round(seconds / DT)):
        fleet.step(DT)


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
        assert 0.0 <= fleet.time() < 0.1
        steps(fleet, 0.1)
        seen = fleet.mocap()
        assert set(seen) == {1, 2, "H0"}
        for m, (x, y, th) in FACING.items():
            s = seen[m]
            assert s.module == m and (s.x, s.y) == pytest.approx((x, y)) and math.cos(s.theta - th) > 0.9999
            assert fleet.time() - 0.05 < s.t <= fleet.time()  # host time of arrival
        assert set(fleet.states()) == {1, 2, "H0"} and fleet.states()[1].battery > 0
        assert fleet.connections() == set()
        assert fleet.stats["accepted"] > 10 and not fleet.stats["dropped"]


def test_step_keeps_time(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        t0 = time.monotonic()
        steps(fleet, 0.5)
        assert time.monotonic() - t0 == pytest.approx(0.5, abs=0.03)
        time.sleep(0.01)  # a slow control step does not stretch the schedule
        steps(fleet, 0.25)
        assert time.monotonic() - t0 == pytest.approx(0.75, abs=0.03)
        assert fleet.time() == pytest.approx(time.monotonic() - t0, abs=0.03)


def test_drive_moves_a_module(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        fleet.drive(1, -0.1, 0.0)
        fleet.drive("H0", 0.0, 1.0)
        steps(fleet, 0.5)
        fleet.drive(1, 0.0, 0.0)
        fleet.drive("H0", 0.0, 0.0)
        steps(fleet, 0.1)
        seen = fleet.mocap()
        assert seen[1].x == pytest.approx(-0.05, abs=0.008) and abs(seen[1].y) < 1e-9
        assert seen["H0"].theta == pytest.approx(0.5, abs=0.08)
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
        t0 = time.monotonic()
        with pytest.raises(ExecutionError, match=r"module 2 stopped answering: no state report for 0\.\d\d s"):
            steps(fleet, 2.0)
        assert time.monotonic() - t0 < fleet.module_timeout + 0.2
        received = emulator.stats["received"]
        assert emulator.fleet.cmd[1] != (0.0, 0.0)
        t1 = time.monotonic()
        fleet.stop()
        assert time.monotonic() - t1 < 0.1
        time.sleep(0.03)
        assert emulator.fleet.cmd[1] == (0.0, 0.0)  # the burst, long before the watchdog
        assert emulator.stats["received"] - received == 5 * 3
        fleet.stop()  # idempotent
    finally:
        fleet.close()
    fleet.stop()  # even closed: never raises


def test_mocap_loss_fails_the_step(emulator):
    with UdpFleet(emulator.fleet_doc) as fleet:
        steps(fleet, 0.1)
        emulator.silence("H0", answers=False, mocap=True)
        t0 = time.monotonic()
        with pytest.raises(ExecutionError, match=r"^motion capture lost module H0 for 0\.\d\d s$"):
            steps(fleet, 2.0)
        assert time.monotonic() - t0 < fleet.mocap_timeout + 0.2


def test_unacknowledged_connector_fails(emulator):
    with UdpFleet(emulator.fleet_doc, ack_timeout=0.2, module_timeout=2.0) as fleet:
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
        t0 = time.monotonic()
        with pytest.raises(ExecutionError, match="within 0.3 s: no state report from modules 1, b; "
                                                 "no motion capture pose of modules 1, b"), \
                UdpFleet(doc, start_timeout=0.3):
            pass
        assert time.monotonic() - t0 < 1.0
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
    t0 = time.monotonic()
    # a restarted host numbers from 1 again: it gets through once the old session has been quiet for 1 s (or
    # once its numbers pass the old ones)
    with UdpFleet(emulator.fleet_doc, key=KEY) as fleet:
        steps(fleet, 0.1)
    assert time.monotonic() - t0 < 2.6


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
        assert x == pytest.approx(0.025, abs=0.006) and np.isfinite(poses["H0"][0])
