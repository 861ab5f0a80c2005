"""MAVLink 2 signing between the companion and the simulated autopilot, over real UDP."""

import dataclasses
import hashlib
import threading
import time

import pytest

from beesight.companion.mavlink.dialect import mavlink, mavutil
from beesight.companion.mavlink.link import LinkError, MavlinkLink
from beesight.companion.mavlink.signing import SigningClock, load_key
from beesight.companion.mavlink.transport import memory_pipe
from beesight.companion.settings import LinkConfig
from beesight.config.errors import ConfigError
from beesight.sitl.config import load_sim_config
from beesight.sitl.flights.ports import free_port
from beesight.sitl.flights.runner import SitlRunner
from beesight.sitl.world.files import load_world


def test_key_file_is_hex_or_a_passphrase(tmp_path):
    hexkey = tmp_path / "hex.key"
    hexkey.write_text("ab" * 32 + "\n")
    assert load_key(hexkey) == bytes.fromhex("ab" * 32)
    phrase = tmp_path / "phrase.key"
    phrase.write_text("bees like flowers\n")
    assert load_key(phrase) == hashlib.sha256(b"bees like flowers").digest()
    empty = tmp_path / "empty.key"
    empty.write_text("")
    with pytest.raises(ConfigError, match="empty.key"):
        load_key(empty)
    with pytest.raises(ConfigError, match="missing.key"):
        load_key(tmp_path / "missing.key")


def test_signing_timestamps_never_repeat_across_restarts(tmp_path):
    clock = SigningClock(tmp_path / "k")
    first = clock.initial()
    clock.persist(first + 10**9)  # a previous run that got far ahead of the wall clock
    assert SigningClock(tmp_path / "k").initial() == first + 10**9 + 1


@pytest.fixture
def signed_sitl(tmp_path):
    key = tmp_path / "sitl.key"
    key.write_text("correct horse battery staple")
    cfg = load_sim_config()
    cfg = dataclasses.replace(
        cfg, sitl=dataclasses.replace(cfg.sitl, signing_key_file=str(key), require_signing=True)
    )
    udp = free_port()
    runner = SitlRunner(load_world("straight_corridor"), cfg, None, [f"udpin:127.0.0.1:{udp}"])
    stop = threading.Event()
    t = threading.Thread(target=runner.run, kwargs={"speedup": 4.0, "should_stop": stop.is_set})
    t.start()
    yield runner, udp, key
    stop.set()
    t.join(timeout=10)
    runner.close()


def _link(udp, key_file, tmp_path):
    cfg = LinkConfig(signing_key_file=str(key_file) if key_file else "", connect_timeout_s=3.0)
    return MavlinkLink.open(f"udpout:127.0.0.1:{udp}", cfg)


def test_the_autopilot_obeys_only_signed_messages(signed_sitl, tmp_path):
    runner, udp, key = signed_sitl
    good = _link(udp, key, tmp_path)
    good.wait_heartbeat()
    assert good.set_mode("GUIDED") == mavlink.MAV_RESULT_ACCEPTED
    good.close()
    assert (tmp_path / "sitl.key.timestamp").is_file(), "timestamp persisted on close"

    unsigned = mavutil.mavlink_connection(f"udpout:127.0.0.1:{udp}", source_system=255)
    wrong = tmp_path / "wrong.key"
    wrong.write_text("not the key")
    impostor = _link(udp, wrong, tmp_path)
    before = runner.server.counters["bad_signature"]
    for _ in range(5):
        unsigned.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 9, 0, 0, 0, 0, 0)
        impostor.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 9)
        time.sleep(0.05)
    time.sleep(0.5)
    assert runner.autopilot.mode == 4, "neither unsigned nor wrong-key commands were obeyed"
    assert runner.server.counters["bad_signature"] - before >= 10
    with pytest.raises(LinkError):
        impostor.wait_heartbeat(timeout_s=1.0)  # its checks reject the autopilot's signature
    impostor.close()


def test_the_signing_timestamp_is_saved_while_running_ahead_of_use(tmp_path):
    """A power cut leaves no clean close: the periodic save, made ahead of the timestamp in
    use, is what keeps a restart (even one whose clock went back) from reusing one."""
    key = tmp_path / "k.key"
    key.write_text("passphrase")
    cfg = dataclasses.replace(LinkConfig(), signing_key_file=str(key))
    a, b = memory_pipe(lambda t, ready: None)
    link = MavlinkLink(a, cfg)
    link.persist_signing()  # as the mission's timer does
    saved = int((tmp_path / "k.key.timestamp").read_text())
    used = link.mav.signing.timestamp
    for _ in range(50):
        link.heartbeat(force=True)
    assert saved > link.mav.signing.timestamp, "saved ahead of what was used since"
    assert saved - used >= 30 * 100_000 - 10
    clock = SigningClock(key)
    clock_now = clock.initial()
    assert clock_now >= saved, "a restart starts past it (the max of saved and now)"


def _autopilot_heartbeat(mav):
    return mav.heartbeat_encode(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 4
    ).pack(mav)


@pytest.mark.parametrize("accept_unsigned", [False, True])
def test_with_a_key_the_companion_refuses_unsigned_input_unless_told(tmp_path, accept_unsigned):
    """An unsigned HEARTBEAT (an impostor's, or an autopilot without the key) is refused and
    counted once a key is configured; ``accept_unsigned`` lets it through."""
    key = tmp_path / "k.key"
    key.write_text("passphrase")
    cfg = LinkConfig(signing_key_file=str(key), accept_unsigned=accept_unsigned)
    a, b = memory_pipe(lambda t, ready: None)
    link = MavlinkLink(a, cfg)
    sender = mavlink.MAVLink(None, 1, 1)
    for _ in range(3):
        b.write(_autopilot_heartbeat(sender))
        link.poll()
    heard = link.state.last_heartbeat_s > float("-inf")
    assert heard is accept_unsigned
    assert (link.counters["bad_signature"] >= 3) is not accept_unsigned
    link.close()
