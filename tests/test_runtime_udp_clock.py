"""runtime.udp (loopback only, bounded) and runtime.clock (injected time, one short real run)."""

import socket
import time

import numpy as np
import pytest

from quadlab.runtime.clock import LockstepClock, RealtimeClock, latency_stats, make_clock
from quadlab.runtime.udp import UdpEndpoint, free_udp_ports, parse_hostport


def _decoder(data: bytes) -> int:
    if not data.startswith(b"OK"):
        raise ValueError("bad")
    return int(data[2:])


def test_udp_send_drain_counts_and_bad():
    with UdpEndpoint() as rx, UdpEndpoint(peer=("127.0.0.1", 0)) as tx:
        assert rx.address[0] == "127.0.0.1"
        rx.decoder = _decoder
        dest = ("127.0.0.1", rx.port)
        for i in range(5):
            assert tx.send(b"OK%d" % i, dest)
        assert tx.send(b"garbage", dest)
        got = rx.wait_for(lambda v: v == 0, 1.0)
        assert got == 0
        time.sleep(0.05)
        rest = rx.drain()
        assert rest == [1, 2, 3, 4]
        assert tx.counters.sent == 6
        assert rx.counters.received == 6
        assert rx.counters.bad == 1
        assert rx.drain() == []  # nothing left, returns at once


def test_udp_wait_for_times_out_and_passes_others():
    with UdpEndpoint(decoder=_decoder) as rx, UdpEndpoint() as tx:
        others = []
        tx.send(b"OK7", ("127.0.0.1", rx.port))
        t0 = time.perf_counter()
        got = rx.wait_for(lambda v: v == 99, 0.2, on_other=others.append)
        elapsed = time.perf_counter() - t0
        assert got is None
        assert others == [7]
        assert 0.19 <= elapsed < 1.0


def test_udp_send_to_dead_port_never_raises():
    (port,) = free_udp_ports(1)
    with UdpEndpoint() as tx:
        for _ in range(3):
            tx.send(b"x", ("127.0.0.1", port))
            tx.drain()  # an ICMP error shows up on the socket: must not raise
        assert tx.counters.sent + tx.counters.send_errors == 3


def test_udp_close_is_idempotent_and_send_needs_peer():
    ep = UdpEndpoint()
    with pytest.raises(ValueError, match="peer"):
        ep.send(b"x")
    ep.close()
    ep.close()
    assert ep.closed


def test_free_ports_distinct():
    ports = free_udp_ports(5)
    assert len(set(ports)) == 5


def test_free_ports_lie_below_the_ephemeral_range_and_can_be_bound(monkeypatch):
    from quadlab.runtime import udp

    low = udp._ephemeral_low()
    ports = free_udp_ports(6)
    if low is not None:  # Linux: where no port-0 bind or unbound send can take them meanwhile
        assert all(udp._DRAW_FROM <= p < low for p in ports)
    for p in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", p))
    # no readable range (another OS): the kernel picks, as before
    monkeypatch.setattr(udp, "_EPHEMERAL_RANGE_FILE", "/nonexistent/ip_local_port_range")
    assert udp._ephemeral_low() is None
    assert len(set(free_udp_ports(3))) == 3


@pytest.mark.parametrize(
    ("text", "expected"),
    [("127.0.0.1:9091", ("127.0.0.1", 9091)), ("6000", ("127.0.0.1", 6000)),
     ("[::1]:6001", ("::1", 6001))],
)
def test_parse_hostport(text, expected):
    assert parse_hostport(text) == expected


@pytest.mark.parametrize("text", ["host:", "host:0", "a:70000", "x:y"])
def test_parse_hostport_rejects(text):
    with pytest.raises(ValueError, match="--mocap-to"):
        parse_hostport(text, "--mocap-to")


class FakeTime:
    """A controllable perf_counter: sleep advances it exactly; work adds given durations."""

    def __init__(self):
        self.t = 100.0
        self.sleeps = []

    def now(self):
        return self.t

    def sleep(self, s):
        self.sleeps.append(s)
        self.t += s


def test_realtime_clock_absolute_deadlines_no_drift():
    ft = FakeTime()
    clk = RealtimeClock(0.01, sleep=ft.sleep, now=ft.now)
    for k in range(1000):
        assert clk.tick() == k
        ft.t += 0.003 + 0.0001 * (k % 7)  # variable work
        clk.done()
    # the 1000th period started exactly at t0 + 999 * dt: errors never accumulate
    assert clk.deadline(999) == pytest.approx(100.0 + 9.99, abs=1e-9)
    assert ft.t == pytest.approx(100.0 + 9.99 + 0.003 + 0.0001 * (999 % 7), abs=1e-9)
    assert clk.missed_deadlines == 0
    st = clk.stats()
    assert st.periods == 1000
    assert st.latency_max_s == pytest.approx(0.0036, abs=1e-9)


def test_realtime_clock_counts_overrun_and_catches_up():
    ft = FakeTime()
    clk = RealtimeClock(0.01, sleep=ft.sleep, now=ft.now)
    clk.tick()
    ft.t += 0.025  # overrun of 2.5 periods
    clk.done()
    assert clk.missed_deadlines == 1
    assert clk.tick() == 1  # catch-up: period 1 starts at once (already late)
    n_sleeps = len(ft.sleeps)
    clk.done()
    assert clk.missed_deadlines == 2  # period 1 also ended after period 2 began
    assert clk.tick() == 2
    assert len(ft.sleeps) == n_sleeps  # period 2 already started (t = 0.025 > 0.02)
    clk.done()
    assert clk.tick() == 3  # back on schedule: waits for t0 + 0.03
    assert ft.t == pytest.approx(100.03)


def test_realtime_clock_skip_late():
    ft = FakeTime()
    clk = RealtimeClock(0.01, skip_late=True, sleep=ft.sleep, now=ft.now)
    clk.tick()
    ft.t += 0.035
    clk.done()
    k = clk.tick()
    assert k == 3  # periods 1, 2 are entirely past; period 3 began at t0 + 0.03
    assert clk.missed_deadlines == 1 + 2


def test_realtime_clock_real_run_is_paced():
    clk = RealtimeClock(0.005)
    t0 = time.perf_counter()
    for _ in range(20):
        clk.tick()
        clk.done()
    elapsed = time.perf_counter() - t0
    assert elapsed >= 19 * 0.005 - 1e-4  # the last tick is period 19's start
    assert elapsed < 2.0


def test_lockstep_clock():
    clk = make_clock("lockstep", 0.01)
    assert isinstance(clk, LockstepClock)
    for k in range(5):
        assert clk.tick() == k
        clk.done()
    assert clk.t_s == pytest.approx(0.04)
    assert clk.missed_deadlines == 0
    assert clk.stats().periods == 5
    with pytest.raises(ValueError, match="clock"):
        make_clock("fast", 0.01)
    with pytest.raises(ValueError, match="period_s"):
        RealtimeClock(0.0)


def test_latency_stats_percentiles():
    st = latency_stats(np.arange(1, 101) * 1e-4, 0.01, 3)
    assert st.latency_p50_s == pytest.approx(50.5e-4)
    assert st.latency_p99_s == pytest.approx(99.01e-4)
    assert st.latency_max_s == pytest.approx(100e-4)
    assert st.missed_deadlines == 3
    empty = latency_stats(np.array([]), 0.01, 0)
    assert np.isnan(empty.latency_p99_s)


# -- real-time scheduling and host diagnostics (runtime/realtime.py) -------------------------
def test_priority_from_env_parses_and_refuses():
    from quadlab.runtime.realtime import ENV_PRIORITY, priority_from_env

    assert priority_from_env({}) is None
    assert priority_from_env({ENV_PRIORITY: "off"}) is None
    assert priority_from_env({ENV_PRIORITY: "50"}) == 50
    for bad in ("0", "100", "high", "-3"):
        with pytest.raises(ValueError, match=ENV_PRIORITY):
            priority_from_env({ENV_PRIORITY: bad})


def test_fly_gives_each_program_its_priority_only_in_real_time():
    from quadlab.runtime.fly import DEFAULT_RT_PRIORITY, FlyOptions, child_priorities

    rt = child_priorities(FlyOptions(architecture="lqr-cascade"))
    assert rt == {"onboard": DEFAULT_RT_PRIORITY, "sitl": DEFAULT_RT_PRIORITY - 1,
                  "ground": DEFAULT_RT_PRIORITY - 2}
    assert child_priorities(FlyOptions(architecture="lqr-cascade", rt_priority=1)) == {
        "onboard": 1, "sitl": 1, "ground": 1}
    off = {"onboard": None, "sitl": None, "ground": None}
    assert child_priorities(FlyOptions(architecture="lqr-cascade", rt_priority=None)) == off
    assert child_priorities(FlyOptions(architecture="lqr-cascade", clock="lockstep")) == off


def test_realtime_clock_reports_wake_lateness_and_gc_pauses():
    import gc

    ft = FakeTime()
    oversleep = iter([0.0, 0.002, 0.0, 0.0])

    def late_sleep(s):  # the OS wakes the loop `oversleep` s after the deadline
        ft.sleep(s + next(oversleep))

    clk = RealtimeClock(0.01, sleep=late_sleep, now=ft.now, rt_priority=None)
    assert clk.scheduling.requested is None and clk.scheduling.refused is None
    for _ in range(4):
        clk.tick()
        ft.t += 0.001  # work
        clk.done()
    gc.collect()
    d = clk.diagnostics()
    assert d["wake_max_s"] == pytest.approx(0.002)
    assert d["wake_p50_s"] == pytest.approx(0.0)
    assert clk.stats().latency_max_s == pytest.approx(0.003)  # lateness + work
    assert d["gc_collections"] >= 1 and d["gc_max_pause_s"] > 0.0
    assert d["involuntary_switches"] >= 0
    assert d["page_faults_major"] >= 0 and d["page_faults_minor"] >= 0

