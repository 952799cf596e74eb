"""Fly a formation leader the way a ground station would: take off, CIRCLE, a square mission.

The formation tool never commands the leader; this script (or a ground
station) does. Plain pymavlink over any address, typically the leader's own
TCP port (``tcp:127.0.0.1:5760`` for SITL instance 0) so that
``mavpilot formation`` can hold UDP 14550. Every wait calls ``pump()``
(e.g. a running FormationController's ``poll``) so both run in one thread.

    python tools/formation_leader.py --connect tcp:127.0.0.1:5760 takeoff --alt 10
    python tools/formation_leader.py --connect tcp:127.0.0.1:5760 circle
    python tools/formation_leader.py --connect tcp:127.0.0.1:5760 square --side 30 --alt 10

Wall-clock timeouts here are a client's backstops, not flight logic.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M


class LeaderError(RuntimeError):
    """The leader did not do what was asked in time; the message says what."""


class Leader:
    """A minimal ground-station link to one vehicle (sysid, compid 1)."""

    def __init__(self, address: str, sysid: int = 1, pump=None, connect_timeout_s: float = 30.0) -> None:
        self.sysid = sysid
        self.pump = pump or (lambda: None)
        deadline = time.monotonic() + connect_timeout_s
        while True:  # the SITL may still be starting
            try:
                self.conn = mavutil.mavlink_connection(address, source_system=255, source_component=190,
                                                       dialect="ardupilotmega")
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise LeaderError(f"cannot connect to {address}") from None
                time.sleep(0.5)
        self.custom_mode = -1
        self.armed = False
        self.rel_alt_m = math.nan
        self.lat_deg = self.lon_deg = math.nan
        self.reached: set[int] = set()
        self.acks: dict[int, int] = {}
        self.wait(lambda: self.custom_mode >= 0 and math.isfinite(self.lat_deg), 30.0, "heartbeat and position")

    # -- plumbing ----------------------------------------------------------------
    def drain(self) -> list:
        out = []
        while True:
            msg = self.conn.recv_msg()
            if msg is None:
                return out
            if msg.get_srcSystem() != self.sysid:
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.type != M.MAV_TYPE_GCS:
                self.custom_mode = msg.custom_mode
                self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "GLOBAL_POSITION_INT":
                self.rel_alt_m, self.lat_deg, self.lon_deg = msg.relative_alt * 1e-3, msg.lat * 1e-7, msg.lon * 1e-7
            elif kind == "MISSION_ITEM_REACHED":
                self.reached.add(msg.seq)
            elif kind == "COMMAND_ACK":
                self.acks[msg.command] = msg.result
            out.append(msg)

    def wait(self, cond, timeout_s: float, what: str, resend=None) -> None:
        deadline = time.monotonic() + timeout_s
        next_send = 0.0
        while not cond():
            now = time.monotonic()
            if now > deadline:
                raise LeaderError(f"leader {self.sysid}: no {what} within {timeout_s:.0f} s")
            if resend is not None and now >= next_send:
                resend()
                next_send = now + 0.5
            self.drain()
            self.pump()
            time.sleep(0.002)

    def command(self, cmd: int, *params: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p[:7])

    # -- flying ------------------------------------------------------------------
    def set_mode(self, name: str, timeout_s: float = 20.0) -> None:
        number = mavutil.mode_mapping_byname(M.MAV_TYPE_HELICOPTER)[name]
        self.wait(lambda: self.custom_mode == number, timeout_s, f"mode {name}",
                  lambda: self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number))

    def arm(self, timeout_s: float = 20.0) -> None:
        self.wait(lambda: self.armed, timeout_s, "arming",
                  lambda: self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))

    def takeoff(self, alt_m: float, timeout_s: float = 60.0) -> None:
        self.set_mode("GUIDED")
        self.arm()
        self.wait(lambda: self.rel_alt_m >= alt_m - 0.5, timeout_s, f"climb to {alt_m} m",
                  lambda: self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_m))

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> bool:
        """PARAM_SET and wait for the echo; False if the vehicle has no such parameter."""
        seen = {}

        def got() -> bool:
            for msg in self.drain():
                if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                    seen["v"] = msg.param_value
            return "v" in seen and abs(seen["v"] - value) < 1e-4

        try:
            self.wait(got, timeout_s, f"PARAM_VALUE {name}",
                      lambda: self.conn.mav.param_set_send(self.sysid, 1, name.encode(), value,
                                                           M.MAV_PARAM_TYPE_REAL32))
            return True
        except LeaderError:
            return False

    def upload_square(self, side_m: float, alt_m: float, timeout_s: float = 20.0) -> int:
        """A square mission (north, then east, ...) from the current position; returns the last seq.

        Seq 0 repeats the first corner, so the square is flown whether the
        autopilot treats seq 0 as home (MAVProxy/QGC rule) or as a waypoint.
        """
        from mavpilot.navigation.geodesy import GeoOrigin, ned_to_lla

        here = GeoOrigin(self.lat_deg, self.lon_deg, 0.0)
        corners = [(0, 0), (0, 0), (side_m, 0), (side_m, side_m), (0, side_m), (0, 0)]
        items = []
        for seq, (n, e) in enumerate(corners):
            lat, lon, _ = ned_to_lla((n, e, 0.0), here)
            items.append(M.MAVLink_mission_item_int_message(
                self.sysid, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                0, 1.0, 0, math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_m, M.MAV_MISSION_TYPE_MISSION))
        done = {}

        def serve() -> bool:
            for msg in self.drain():
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq < len(items):
                    self.conn.mav.send(items[msg.seq])
                elif kind == "MISSION_ACK":
                    done["result"] = msg.type
            return "result" in done

        self.conn.mav.mission_count_send(self.sysid, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
        self.wait(serve, timeout_s, "MISSION_ACK")
        if done["result"] != M.MAV_MISSION_ACCEPTED:
            raise LeaderError(f"mission upload refused: MISSION_ACK type {done['result']}")
        return len(items) - 1

    def start_mission(self) -> None:
        self.reached.clear()
        self.set_mode("AUTO")
        self.command(M.MAV_CMD_MISSION_START, 0, 0)

    def close(self) -> None:
        self.conn.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp:127.0.0.1:5760")
    ap.add_argument("--sysid", type=int, default=1)
    ap.add_argument("action", choices=["takeoff", "circle", "square"])
    ap.add_argument("--alt", type=float, default=10.0)
    ap.add_argument("--side", type=float, default=30.0)
    args = ap.parse_args(argv)
    try:
        ldr = Leader(args.connect, args.sysid)
        if args.action == "takeoff":
            ldr.takeoff(args.alt)
        elif args.action == "circle":
            ldr.set_param("NAV_CIRC_YAW", 1.0)  # mavpilot: yaw along track (other autopilots: ignored)
            ldr.set_mode("CIRCLE")
        else:
            last = ldr.upload_square(args.side, args.alt)
            ldr.start_mission()
            print(f"square mission started, last seq {last}")
    except LeaderError as exc:
        print(f"formation_leader: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
