"""The link's telemetry upkeep and figures: the streams the companion asks for (and asks
for again after a reboot, a link outage or a silent stream), and the link's counts for logs.
A mixin of :class:`companion.mavlink.link.MavlinkLink`."""

from __future__ import annotations

import logging

from beesight.companion.mavlink.dialect import mavlink
from beesight.config.errors import BeesightError

log = logging.getLogger("beesight.link")
STREAM_STALE_S = 1.0  # no ATTITUDE this long while heartbeats come: ask again
STREAM_RETRY_S = 1.0


class StreamUpkeep:
    def _stream_requests(self):
        """ATTITUDE (derotation), LOCAL_POSITION_NED (height, velocity) and HEARTBEAT: a
        pilot's mode change is known at the next heartbeat, so at 10 Hz the companion stops
        within 0.1 s of it rather than 1 s (ArduPilot: the heartbeat's interval is settable,
        GCS_Common.cpp ``set_ap_message_interval``; PX4: its HEARTBEAT stream,
        mavlink_main.cpp ``configure_stream``)."""
        return (
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, self.cfg.attitude_rate_hz),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.cfg.position_rate_hz),
            (mavlink.MAVLINK_MSG_ID_HEARTBEAT, self.cfg.heartbeat_rate_hz),
        )

    def request_streams(self, confirm: bool = False) -> dict[int, int | None]:
        """Ask for ATTITUDE and LOCAL_POSITION_NED at our rates (MAV_CMD_SET_MESSAGE_INTERVAL).
        ``confirm``: wait for each COMMAND_ACK, resending as :meth:`command_ack` does; the
        MAV_RESULT per message id (None: no ACK), logged."""
        self._last_stream_request_s = self.clock.now()
        results: dict[int, int | None] = {}
        for msg_id, rate in self._stream_requests():
            if not confirm:
                self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate)
                continue
            try:
                results[msg_id] = self.command_ack(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate, timeout_s=3.0
                )
            except BeesightError:  # no ACK (LinkError)
                results[msg_id] = None
            level = logging.INFO if results[msg_id] == 0 else logging.WARNING
            log.log(level, "stream %d at %g Hz: MAV_RESULT %s", msg_id, rate, results[msg_id])
        return results

    def maintain_streams(self) -> str | None:
        """Ask for the streams again when the autopilot rebooted (its boot time went back),
        the link came back after a heartbeat gap, or ATTITUDE stopped while heartbeats
        come (an autopilot sends only HEARTBEAT until asked, after every boot); at most once
        a second. Returns why it asked, or None."""
        now = self.clock.now()
        st = self.state
        if now - st.last_heartbeat_s > self.cfg.heartbeat_timeout_s:
            return None  # nobody to ask
        if now - self._last_stream_request_s < STREAM_RETRY_S:
            return None
        why = None
        if self.boot_time.reboots > self._reboots_handled:
            self._reboots_handled = self.boot_time.reboots
            why = "the autopilot rebooted"
        elif self._link_returned:
            why = "the link came back"
        elif now - st.last_attitude_s > STREAM_STALE_S:
            why = f"no ATTITUDE for {STREAM_STALE_S:g} s"
        if why is None:
            return None
        self._link_returned = False
        log.warning("requesting the telemetry streams again: %s", why)
        self.request_streams()
        return why

    def figures(self) -> dict:
        """Link figures for logs and reports: packets each way, lost (sequence gaps)."""
        c = self.counters
        received = c["rx"] + c["rx_lost"]
        return {
            "tx_packets": c["tx"],
            "rx_packets": c["rx"],
            "rx_lost": c["rx_lost"],
            "rx_loss_percent": round(100.0 * c["rx_lost"] / received, 3) if received else 0.0,
            "setpoints": c["setpoints"],
            "foreign": c["foreign"],
            "bad_data": c["bad_data"] + c["decode_error"],
            "bad_signature": c["bad_signature"],
            "autopilot_reboots": self.boot_time.reboots,
        }
