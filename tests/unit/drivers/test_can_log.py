"""Bus traces (drivers/can_log.py): what the logging bus writes, read back by python-can's own
readers — an independent implementation of each format."""

from __future__ import annotations

import can
import pytest

from safehrc.drivers.can_log import CanLog, LoggingBus, check_log_path
from safehrc.errors import ConfigError

READERS = {".asc": can.ASCReader, ".blf": can.BLFReader, ".log": can.CanutilsLogReader}


def _frames(n: int) -> list[can.Message]:
    return [
        can.Message(
            arbitration_id=0x181 + i % 3, data=bytes([i % 256, 1, 2, 3, 4, 5]), is_extended_id=False
        )
        for i in range(n)
    ]


@pytest.mark.parametrize("suffix", sorted(READERS))
def test_sent_and_received_frames_read_back_with_direction(tmp_path, suffix):
    path = tmp_path / f"trace{suffix}"
    channel = f"log-test-{suffix[1:]}"
    log = CanLog(path, period_s=1e-3)
    master = LoggingBus(can.Bus(interface="virtual", channel=channel), log, "can0")
    drive = can.Bus(interface="virtual", channel=channel)
    try:
        master.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        for msg in _frames(5):
            drive.send(msg)
        got = [master.recv(timeout=1.0) for _ in range(5)]
        master.send(
            can.Message(arbitration_id=0x201, data=b"\x0f\x00\x10\x00", is_extended_id=False)
        )
    finally:
        master.shutdown()
        drive.shutdown()
        log.close()
    assert all(g is not None for g in got)
    read = list(READERS[suffix](str(path)))
    assert [m.arbitration_id for m in read] == [0x080, 0x181, 0x182, 0x183, 0x181, 0x182, 0x201]
    assert [m.is_rx for m in read] == [False, True, True, True, True, True, False]
    assert bytes(read[1].data) == bytes([0, 1, 2, 3, 4, 5])
    assert bytes(read[-1].data) == b"\x0f\x00\x10\x00"
    # lockstep stamps: the SYNC opens cycle 1 at t = 0, the frames after it keep their order
    stamps = [m.timestamp - read[0].timestamp for m in read]
    assert stamps == sorted(stamps) and stamps[-1] == pytest.approx(6e-6, abs=1e-7)
    assert log.frames == 7 and log.dropped == 0


def test_an_echoed_own_frame_is_logged_once(tmp_path):
    path = tmp_path / "echo.log"
    log = CanLog(path)
    bus = LoggingBus(
        can.Bus(interface="virtual", channel="log-echo", receive_own_messages=True), log, "vcan0"
    )
    try:
        bus.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        echo = bus.recv(timeout=1.0)
    finally:
        bus.shutdown()
        log.close()
    assert echo is not None and echo.arbitration_id == 0x080  # the bus did echo it
    read = list(can.CanutilsLogReader(str(path)))
    assert len(read) == 1 and not read[0].is_rx and read[0].channel == "vcan0"


def test_realtime_frames_reach_the_file_in_order_through_the_writer_process(tmp_path):
    path = tmp_path / "realtime.log"
    log = CanLog(path)
    sent = _frames(300)
    for i, msg in enumerate(sent):
        msg.timestamp = 1000.0 + i * 1e-3  # a receive stamp: kept for received frames
        log.record(msg, i % 2 == 0, ("can0", "can1")[i % 3 == 0])
    log.close()
    read = list(can.CanutilsLogReader(str(path)))
    assert [m.arbitration_id for m in read] == [m.arbitration_id for m in sent]
    assert [bytes(m.data) for m in read] == [bytes(m.data) for m in sent]
    assert [m.is_rx for m in read] == [i % 2 == 0 for i in range(300)]
    assert [m.channel for m in read] == [("can0", "can1")[i % 3 == 0] for i in range(300)]
    assert read[0].timestamp == pytest.approx(1000.0)  # received: the bus's stamp
    summary = log.summary()
    assert (summary["frames"], summary["dropped"], summary["written"]) == (300, 0, 300)
    assert summary["writer_error"] is None


def test_realtime_log_drops_and_counts_on_a_full_ring_never_blocks(tmp_path):
    log = CanLog(tmp_path / "full.asc", capacity=4, start_delay_s=60.0)  # nothing drains yet
    for msg in _frames(10):
        log.record(msg, True, "can0")
    assert (log.frames, log.dropped) == (4, 6)
    log.close()  # stops the delay: the writer writes what the ring holds
    assert log.written == 4 and log.writer_error is None
    assert len(list(can.ASCReader(str(tmp_path / "full.asc")))) == 4


def test_realtime_close_is_idempotent_and_a_dead_writer_is_reported(tmp_path):
    log = CanLog(tmp_path / "dead.blf", capacity=8, start_delay_s=60.0)
    log._process.kill()
    log._process.join()
    for msg in _frames(20):  # the ring fills: dropped and counted, the caller never waits
        log.record(msg, False, "can0")
    assert (log.frames, log.dropped) == (8, 12)
    log.close()
    log.close()
    log.record(_frames(1)[0], False, "can0")  # after close: counted as dropped, no fault
    summary = log.summary()
    assert summary["written"] == 0 and summary["dropped"] == 13
    assert "ended early" in summary["writer_error"]


def test_an_unwritable_realtime_trace_is_a_config_error_before_any_writer(tmp_path):
    (tmp_path / "folder.asc").mkdir()
    with pytest.raises(ConfigError, match=r"folder\.asc"):
        CanLog(tmp_path / "folder.asc")


def test_the_cycle_may_rewrite_a_sent_buffer_the_trace_keeps_what_was_sent(tmp_path):
    log = CanLog(tmp_path / "reuse.blf")
    msg = can.Message(arbitration_id=0x201, data=bytearray(4), is_extended_id=False)
    for value in range(3):
        msg.data[0] = value
        log.record(msg, False, "can0")
    log.close()
    assert [m.data[0] for m in can.BLFReader(str(tmp_path / "reuse.blf"))] == [0, 1, 2]


@pytest.mark.parametrize("name", ["trace.txt", "trace", "missing-dir/trace.asc"])
def test_a_bad_trace_path_is_a_config_error_naming_the_file(tmp_path, name):
    with pytest.raises(ConfigError, match="trace"):
        check_log_path(tmp_path / name)


def test_mf4_needs_asammdf(tmp_path):
    try:
        import asammdf  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match="asammdf"):
            check_log_path(tmp_path / "trace.mf4")
    else:
        assert check_log_path(tmp_path / "trace.mf4").suffix == ".mf4"


def test_lockstep_log_waits_on_a_full_ring_and_loses_nothing(tmp_path):
    path = tmp_path / "wait.log"
    log = CanLog(path, period_s=1e-3, capacity=4, start_delay_s=0.3)  # the ring fills at once
    frames = _frames(40)
    for msg in frames:
        log.record(msg, True, "can0")
    log.close()
    summary = log.summary()
    assert (summary["frames"], summary["dropped"], summary["written"]) == (40, 0, 40)
    assert summary["writer_error"] is None
    read = list(can.CanutilsLogReader(str(path)))
    assert [bytes(m.data) for m in read] == [bytes(m.data) for m in frames]
    assert all(m.timestamp == 0.0 for m in read)  # no SYNC yet: the setup's time


def test_lockstep_log_with_a_dead_writer_drops_and_counts_instead_of_waiting(tmp_path):
    log = CanLog(tmp_path / "dead.asc", period_s=1e-3, capacity=4, start_delay_s=60.0)
    log._process.kill()
    log._process.join()
    for msg in _frames(10):
        log.record(msg, False, "can0")
    assert (log.frames, log.dropped) == (4, 6)
    log.close()
    assert log.written == 0 and "ended early" in log.summary()["writer_error"]
