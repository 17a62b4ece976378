"""The UDP emulator on loopback: virtual modules driven by hand-made datagrams."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import struct
import threading
import time
import zlib

import numpy as np
import pytest
import yaml

from smores_cli.core.errors import ExecutionError
from smores_cli.core.geometry import Face
from smores_cli.execution.fleet import wheel_speeds
from smores_cli.execution.link import protocol
from smores_cli.execution.link.emulator import HEARTBEAT_PERIOD, STATE_PERIOD, WATCHDOG, Emulator, serve

FACING = {1: (0.0, 0.0, 0.0), 2: (0.082, 0.002, math.pi)}  # TOP faces 2 mm apart, inside the acceptance
KEY = b"emulator test key"


class Client:
    """A hand-driven host: one socket, datagrams numbered per destination port."""

    def __init__(self, key=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.5)
        self.seq = {}
        self.key = key

    def datagram(self, module, body, port, seq=None, key=None):
        if seq is None:
            seq = self.seq[port] = self.seq.get(port, 0) + 1
        return protocol.encode(str(module), seq, body, key=self.key if key is None else key)

    def send(self, module, body, port, **kw):
        data = self.datagram(module, body, port, **kw)
        self.sock.sendto(data, ("127.0.0.1", port))
        return data

    def raw(self, data, port):
        self.sock.sendto(data, ("127.0.0.1", port))

    def replies(self, wait=0.3, key=None):
        """Every datagram that arrives within ``wait`` s, decoded."""
        out, until = [], time.monotonic() + wait
        while time.monotonic() < until:
            self.sock.settimeout(max(1e-3, until - time.monotonic()))
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                break
            out.append(protocol.decode(data, key=self.key if key is None else key))
        return out

    def close(self):
        self.sock.close()


@pytest.fixture
def client():
    c = Client()
    yield c
    c.close()


def port_of(doc, m):
    return doc["modules"][m]["port"]


def true_pose(emu, m):
    p = emu.state()["poses"][m]
    return np.array([p["x"], p["y"], p["theta"]])


def drive_for(client, port, module, v, omega, seconds, hz=50.0):
    w = wheel_speeds(v, omega)
    until = time.monotonic() + seconds
    while time.monotonic() < until:
        client.send(module, protocol.Wheel(w.left, w.right), port)
        time.sleep(1.0 / hz)


def test_start_stop_documents():
    poses = {1: (0.1, 0.2, 0.3), "H0": (-0.5, 0.0, 1.0), 3: (0.4, 0.4, -1.0)}
    emu = Emulator(poses, helpers=["H0"])
    doc = emu.start()
    assert list(doc["modules"]) == [1, 3, "H0"]  # id_key order, ids keep their type
    ports = [v["port"] for v in doc["modules"].values()] + [doc["mocap"]["port"]]
    assert len(set(ports)) == 4 and all(p > 0 for p in ports)
    assert all(v["host"] == "127.0.0.1" for v in [*doc["modules"].values(), doc["mocap"]])
    assert emu.running
    state = emu.stop()
    assert not emu.running
    assert emu.stop() is state  # idempotent
    for m, (x, y, th) in poses.items():
        assert state["poses"][m] == pytest.approx({"x": x, "y": y, "theta": th})
    assert state["connections"] == []


def test_every_interface_is_named_so_in_the_fleet_document():
    """``--bind ""`` binds every interface; the fleet document says 0.0.0.0, a host ``smores execute`` takes
    (``''`` it refuses)."""
    with Emulator({1: (0.0, 0.0, 0.0)}, bind="") as emu:
        doc = emu.fleet_doc
        assert {v["host"] for v in [*doc["modules"].values(), doc["mocap"]]} == {"0.0.0.0"}


def _fixed_base_emulator(tries: int = 5):
    """An emulator of two modules on a fixed base port: a free ephemeral port and the two after it.  Another
    process (the suite's other worker among them) may take one of them between the probe and the bind: then
    another base is tried."""
    for _ in range(tries):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base > 65000:
            continue
        emu = Emulator({"b": (0, 0, 0), 2: (1, 0, 0)}, base_port=base)
        try:
            emu.start()
        except ExecutionError:
            continue
        return emu, base
    pytest.skip("no free range of three ports found for a fixed base port")


def test_fixed_base_port():
    emu, base = _fixed_base_emulator()
    with emu:
        doc = emu.fleet_doc
        assert doc["modules"][2]["port"] == base and doc["modules"]["b"]["port"] == base + 1
        assert doc["mocap"]["port"] == base + 2


def test_wheel_drives_straight_then_watchdog_stops(client):
    with Emulator({1: (0.0, 0.0, 0.0), 2: (1.0, 0.0, 0.0)}) as emu:
        port = port_of(emu.fleet_doc, 1)
        v = 0.1
        t0 = time.monotonic()
        drive_for(client, port, 1, v, 0.0, 0.5)
        t_last = time.monotonic()
        states = [d for d in client.replies(0.05) if isinstance(d.body, protocol.State)]
        assert states and all(d.module == "1" for d in states)
        assert states[-1].body.last_seq == client.seq[port]
        assert states[-1].body.dofs[0] > 0 and states[-1].body.dofs[0] == pytest.approx(states[-1].body.dofs[1])
        time.sleep(WATCHDOG + 0.15)
        stopped = true_pose(emu, 1)
        assert emu.fleet.cmd[1] == (0.0, 0.0)  # the watchdog
        time.sleep(0.2)
        assert np.allclose(true_pose(emu, 1), stopped)  # and it stays put
        # driven from the first Wheel until the watchdog, 250 ms after the last one
        expected = v * (t_last - t0 + WATCHDOG)
        assert stopped[0] == pytest.approx(expected, abs=0.012)
        assert abs(stopped[1]) < 1e-9 and abs(stopped[2]) < 1e-9
        assert np.allclose(true_pose(emu, 2), (1.0, 0.0, 0.0))  # the other module never moved


def test_wheel_turns_in_place(client):
    with Emulator({1: (0.0, 0.0, 0.0)}) as emu:
        port = port_of(emu.fleet_doc, 1)
        drive_for(client, port, 1, 0.0, 1.0, 0.4)
        client.send(1, protocol.Wheel(0.0, 0.0), port)
        time.sleep(0.05)
        x, y, th = true_pose(emu, 1)
        assert abs(x) < 1e-9 and abs(y) < 1e-9
        assert th == pytest.approx(0.4, abs=0.06)  # omega = R (right - left) / B


def test_connector_ack_and_connection(client):
    with Emulator(FACING) as emu:
        port = port_of(emu.fleet_doc, 1)
        client.send(1, protocol.Wheel(0.0, 0.0), port)  # let the module know its host
        data = client.send(1, protocol.Connector(Face.TOP, True), port)
        seq = protocol.decode(data).seq
        replies = client.replies(0.3)
        acks = [d for d in replies if isinstance(d.body, protocol.Ack)]
        assert [a.body for a in acks] == [protocol.Ack(seq, protocol.MsgType.CONNECTOR, True)]
        assert acks[0].module == "1"
        assert isinstance(replies[replies.index(acks[0]) + 1].body, protocol.State)  # then a State
        assert any(isinstance(d.body, protocol.Heartbeat) for d in replies)  # 5 Hz to the host
        states = [d.body for d in replies if isinstance(d.body, protocol.State)]
        assert states[-1].energised == {Face.TOP} and states[-1].connected == {Face.TOP}  # periodic States
        assert states[-1].battery > 0
        client.send(1, protocol.Dof(3, 0.5), port)  # TILT turns there at JOINT_SPEED (1 rad/s): 0.5 s
        soon = [d.body for d in client.replies(0.05) if isinstance(d.body, protocol.State)][-1]
        assert 0.0 <= soon.dofs[3] < 0.5
        last = [d.body for d in client.replies(0.7) if isinstance(d.body, protocol.State)][-1]
        assert last.dofs[3] == pytest.approx(0.5)
        state = emu.stop()
    assert state["connections"] == [{"a": 1, "face_a": "TOP", "b": 2, "face_b": "TOP"}]
    assert state["poses"][2] == {"x": 0.082, "y": 0.002, "theta": math.pi}
    # the energised face pulls its module home onto the other face
    assert state["poses"][1] == pytest.approx({"x": 0.002, "y": 0.002, "theta": 0.0}, abs=1e-12)


def _recrc(data: bytes) -> bytes:
    body = data[:-4]
    return body + struct.pack("<I", zlib.crc32(body))


def _garbage(rng, valid: bytes, port_module, n=2000):
    """Random bytes, truncated and bit-flipped valid datagrams, wrong magic/version/type/module."""
    out = []
    for i in range(n):
        kind = i % 8
        if kind == 0:
            out.append(rng.bytes(int(rng.integers(0, 200))))
        elif kind == 1:
            out.append(valid[:int(rng.integers(0, len(valid)))])
        elif kind == 2:
            b = bytearray(valid)
            bit = int(rng.integers(0, 8 * len(b)))
            b[bit // 8] ^= 1 << bit % 8
            out.append(bytes(b))
        elif kind == 3:
            out.append(_recrc(b"XX" + valid[2:]))  # wrong magic, right checksum
        elif kind == 4:
            out.append(_recrc(valid[:2] + bytes([2]) + valid[3:]))  # version 2
        elif kind == 5:
            out.append(_recrc(valid[:3] + bytes([99]) + valid[4:]))  # unknown type
        elif kind == 6:
            out.append(protocol.encode("77", 10 + i, protocol.Wheel(9.0, 9.0)))  # not this module
        else:
            out.append(protocol.encode(port_module, 10 + i, protocol.State((0, 0, 0, 0), (), (), 7.0, 0)))  # wrong way
    return out


def test_garbage_changes_nothing(client):
    with Emulator({1: (0.0, 0.0, 0.0), 2: (0.5, 0.0, 0.0)}) as emu:
        port = port_of(emu.fleet_doc, 1)
        valid = protocol.encode("1", 5, protocol.Wheel(8.0, 8.0))
        junk = _garbage(np.random.default_rng(7), valid, "1")
        for i, data in enumerate(junk):
            client.raw(data, port if i % 4 else emu.fleet_doc["mocap"]["port"])
            if i % 200 == 0:
                time.sleep(0.005)  # stay within the socket buffer
        deadline = time.monotonic() + 3.0
        while emu.stats["received"] < len(junk) and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.05)
        stats = emu.stats
        assert emu.running
        assert stats["received"] == len(junk)
        assert sum(stats["dropped"].values()) == len(junk)
        for reason in ("length", "crc", "magic", "version", "type", "module", "unexpected"):
            assert stats["dropped"].get(reason, 0) > 0, reason
        assert np.allclose(true_pose(emu, 1), (0.0, 0.0, 0.0)) and emu.fleet.cmd[1] == (0.0, 0.0)
        assert stats["sent"] == 0  # nothing was answered, nobody subscribed
        client.send(1, protocol.Wheel(0.0, 0.0), port, seq=10**6)  # still serving (past the junk's numbers)
        assert any(isinstance(d.body, protocol.State) for d in client.replies(0.2))


def test_key_refuses_unauthenticated_and_replayed():
    client = Client(key=KEY)
    try:
        with Emulator({1: (0.0, 0.0, 0.0)}, key=KEY) as emu:
            port = port_of(emu.fleet_doc, 1)
            go = wheel_speeds(0.1, 0.0)
            captured = client.datagram(1, protocol.Wheel(go.left, go.right), port, seq=3)  # an old moving command
            stop = client.send(1, protocol.Wheel(0.0, 0.0), port, seq=5)
            replies = client.replies(0.1)  # decoded with KEY: signed
            assert any(isinstance(d.body, protocol.State) and d.body.last_seq == 5 for d in replies)
            client.raw(protocol.encode("1", 7, protocol.Wheel(go.left, go.right)), port)  # unsigned
            client.raw(protocol.encode("1", 8, protocol.Wheel(go.left, go.right), key=b"wrong"), port)
            client.raw(captured, port)  # replayed (older than what was accepted)
            client.raw(stop, port)  # replayed (a duplicate)
            late = [d.body for d in client.replies(0.3)]
            assert all(b.last_seq == 5 for b in late if isinstance(b, protocol.State))  # only periodic ones
            assert all(isinstance(b, (protocol.State, protocol.Heartbeat)) for b in late)
            assert np.allclose(true_pose(emu, 1), (0.0, 0.0, 0.0))
            assert emu.stats["dropped"] == {"auth": 2, "replay": 2}
            client.send(1, protocol.Wheel(go.left, go.right), port, seq=9)  # the real thing moves it
            time.sleep(0.1)
            assert true_pose(emu, 1)[0] > 0.002
    finally:
        client.close()


def test_new_host_session_is_accepted(client):
    with Emulator({1: (0.0, 0.0, 0.0)}) as emu:
        port = port_of(emu.fleet_doc, 1)
        client.send(1, protocol.Wheel(0.0, 0.0), port, seq=500)
        assert client.replies(0.1)
        other = Client()  # a second run of the host numbers from 1 again
        try:
            other.send(1, protocol.Wheel(0.0, 0.0), port)
            states = [d.body for d in other.replies(0.1) if isinstance(d.body, protocol.State)]
            assert states and states[0].last_seq == 1
        finally:
            other.close()


def test_a_module_reports_on_its_own_clock(client):
    """With no command at all (a Heartbeat only tells it where the host is), a module sends a State every
    STATE_PERIOD (25 ms) and a Heartbeat every HEARTBEAT_PERIOD (0.2 s), both on its clock: 8 States a
    Heartbeat, whatever the speed of the machine (the old rule, every 100 ms, gave 2)."""
    assert STATE_PERIOD == 0.025 and HEARTBEAT_PERIOD == 0.2
    with Emulator({1: (0.0, 0.0, 0.0)}) as emu:
        client.send(1, protocol.Heartbeat(0.0), port_of(emu.fleet_doc, 1))
        got = []
        deadline = time.monotonic() + 60  # a hang guard
        while sum(isinstance(d.body, protocol.Heartbeat) for d in got) < 6:
            assert time.monotonic() < deadline
            got += client.replies(0.1)
    beats = [i for i, d in enumerate(got) if isinstance(d.body, protocol.Heartbeat)]
    states = sum(isinstance(d.body, protocol.State) for d in got[beats[0]:beats[-1]])
    assert all(isinstance(d.body, (protocol.State, protocol.Heartbeat)) for d in got)
    assert states / (len(beats) - 1) >= 6  # 8 but for ticks of a busy machine caught up in one


def test_mocap_subscription(client):
    with Emulator({1: (0.1, 0.2, 0.3), "x": (0.0, 0.0, 0.0)}, rate_hz=100.0) as emu:
        mport = emu.fleet_doc["mocap"]["port"]
        assert client.replies(0.1) == []  # nothing before subscribing
        client.send("", protocol.Heartbeat(0.0), mport)
        got = [d for d in client.replies(0.3)]
        assert len(got) > 15 and all(d.module == "" and isinstance(d.body, protocol.Mocap) for d in got)
        seqs = [d.seq for d in got]
        assert seqs == list(range(1, len(seqs) + 1))
        last = {r.module: r for r in got[-1].body.poses}
        assert set(last) == {"1", "x"}
        assert (last["1"].x, last["1"].y, last["1"].theta) == pytest.approx((0.1, 0.2, 0.3))
        assert 0.2 < last["1"].t < 1.0
        emu.silence("x", answers=False, mocap=True)
        client.replies(0.05)  # what was on its way already
        assert {r.module for d in client.replies(0.1) for r in d.body.poses} == {"1"}


def test_loss_and_latency(client):
    with Emulator({1: (0.0, 0.0, 0.0)}, loss=0.3, latency=0.05, seed=1) as emu:
        port = port_of(emu.fleet_doc, 1)
        sent_at = time.monotonic()
        for _ in range(40):
            client.send(1, protocol.Wheel(0.0, 0.0), port)
        client.sock.settimeout(1.0)
        client.sock.recvfrom(65535)
        assert time.monotonic() - sent_at >= 0.09  # 50 ms in, 50 ms out
        time.sleep(0.2)
        stats = emu.stats
        assert stats["received"] == 40
        assert 0 < stats["dropped"]["loss-in"] < 25 and stats["dropped"].get("loss-out", 0) > 0


def test_serve_writes_documents_and_stops_on_event(tmp_path, client):
    fleet_out, state_out = tmp_path / "FLEET.yaml", tmp_path / "STATE.json"
    stop = threading.Event()
    result = {}
    thread = threading.Thread(target=lambda: result.update(state=serve(
        {1: (0.0, 0.0, 0.0), "H": (0.3, 0.0, 0.0)}, ["H"], fleet_out=str(fleet_out), state_out=str(state_out),
        stop_event=stop)))
    thread.start()
    try:
        deadline = time.monotonic() + 5.0
        while not fleet_out.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        doc = yaml.safe_load(fleet_out.read_text())
        assert set(doc["modules"]) == {1, "H"}  # the int id stays an int
        assert not state_out.exists()
        port = doc["modules"][1]["port"]
        client.send(1, protocol.Wheel(1.0, 1.0), port)  # serving as soon as the file is there
        assert any(isinstance(d.body, protocol.State) for d in client.replies(0.1))
        assert [p.name for p in tmp_path.iterdir()] == ["FLEET.yaml"]  # no temporary left behind
    finally:
        stop.set()
        thread.join(5.0)
    assert not thread.is_alive()
    saved = json.loads(state_out.read_text())
    assert saved == json.loads(json.dumps(result["state"]))
    assert saved["poses"]["1"]["x"] > 0.0 and saved["poses"]["H"]["x"] == 0.3


def test_serve_stops_on_sigterm(tmp_path):
    fleet_out = tmp_path / "fleet.yaml"
    before = signal.getsignal(signal.SIGTERM)

    def kill_when_serving():
        deadline = time.monotonic() + 5.0
        while not fleet_out.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    killer = threading.Thread(target=kill_when_serving)
    killer.start()
    state = serve({"a": (1.0, 2.0, 0.0)}, fleet_out=str(fleet_out))
    killer.join()
    assert state["poses"]["a"] == {"x": 1.0, "y": 2.0, "theta": 0.0}
    assert signal.getsignal(signal.SIGTERM) is before  # handlers restored


def test_port_in_use_is_an_execution_error():
    with Emulator({1: (0.0, 0.0, 0.0)}) as emu:
        taken = emu.fleet_doc["modules"][1]["port"]
        with pytest.raises(ExecutionError, match=f"cannot bind a UDP socket to 127.0.0.1:{taken}"):
            Emulator({1: (0.0, 0.0, 0.0)}, base_port=taken).start()
