#!/usr/bin/env python3
"""Fly mavpilot SITL from a plain pymavlink script: copy the function you need.

Start SITL first (``mavpilot sitl --vehicle heli``), then for example::

    python tools/examples/pymavlink_flight.py demo              # everything below in order
    python tools/examples/pymavlink_flight.py calibrate         # on the ground, level and still
    python tools/examples/pymavlink_flight.py takeoff --alt 10
    python tools/examples/pymavlink_flight.py square --side 20
    python tools/examples/pymavlink_flight.py mission
    python tools/examples/pymavlink_flight.py tune HCAS_KV_XY -0.05
    python tools/examples/pymavlink_flight.py land

Each step waits on what the vehicle reports (mode, armed flag, position),
with generous timeouts measured in the vehicle's own time (``time_boot_ms``
of its messages), so the script works the same at any SITL speed-up.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: speak MAVLink 2 like the vehicle
from pymavlink import mavutil, mavwp  # noqa: E402

MAV = mavutil.mavlink
# type_mask for "position only" (ignore velocity, acceleration, yaw, yaw rate).
POSITION_ONLY = 0b0000_1101_1111_1000


def connect(address: str = "udpin:0.0.0.0:14550"):
    """Open a link and wait for the autopilot's heartbeat."""
    m = mavutil.mavlink_connection(address, source_system=245, source_component=190)
    m.wait_heartbeat(timeout=30)
    print(f"connected: sysid {m.target_system}, mode {m.flightmode}")
    return m


def wait_until(m, predicate, what: str, timeout_s: float = 60.0):
    """Read messages until ``predicate(msg)`` holds; ``timeout_s`` is vehicle time.

    It counts from the first message after this client has read all that was
    queued: at a high speedup a busy client can be seconds of vehicle time
    behind, and the answer to a request sits after that backlog.
    """
    start = None
    live = False
    wall_deadline = time.monotonic() + max(timeout_s, 120.0)
    while time.monotonic() < wall_deadline:
        msg = m.recv_match(blocking=False)
        if msg is None:
            live = True  # caught up: what comes next is current
            msg = m.recv_match(blocking=True, timeout=0.5)
            if msg is None:
                continue
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None and live:
            start = boot_ms if start is None else start
            if (boot_ms - start) / 1000.0 > timeout_s:
                break
        if predicate(msg):
            return msg
    raise TimeoutError(f"timed out waiting for {what}")


def recv(m, types, timeout_s: float = 30.0):
    """Next message of one of ``types``."""
    return wait_until(m, lambda msg: msg.get_type() in types, f"{types}", timeout_s)


def wait_prearm(m, timeout_s: float = 60.0) -> None:
    """Wait until SYS_STATUS reports the pre-arm checks passing (GUIDED needs a position)."""
    wait_until(m, lambda x: x.get_type() == "SYS_STATUS" and
               x.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_PREARM_CHECK, "pre-arm checks", timeout_s)


def set_mode(m, name: str, attempts: int = 20) -> None:
    """Request a mode until the heartbeat shows it (GUIDED is refused until the pre-arm checks pass)."""
    number = m.mode_mapping()[name]
    for _ in range(attempts):
        m.set_mode(name)
        try:
            wait_until(m, lambda msg: msg.get_type() == "HEARTBEAT" and msg.custom_mode == number,
                       f"mode {name}", 3.0)
        except TimeoutError:
            continue
        print(f"mode {name}")
        return
    raise RuntimeError(f"mode {name} refused: see the vehicle's STATUSTEXT messages")


def arm(m) -> None:
    """Arm after the pre-arm checks pass (the vehicle refuses with a STATUSTEXT otherwise)."""
    for _ in range(20):
        m.arducopter_arm()
        ack = recv(m, ("COMMAND_ACK",), 5.0)
        if ack.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM and ack.result == MAV.MAV_RESULT_ACCEPTED:
            print("armed")
            return
        wait_until(m, lambda msg: msg.get_type() == "SYS_STATUS", "status", 5.0)
    raise RuntimeError("arming refused: see the vehicle's STATUSTEXT messages")


def calibrate_accel(m, level_only: bool = False) -> None:
    """Pre-flight accelerometer calibration, disarmed, level and still (MAVProxy ``accelcalsimple``
    / ``ahrstrim``): ACK IN_PROGRESS, a few seconds of averaging, then the result."""
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_PREFLIGHT_CALIBRATION,
                            0, 0, 0, 0, 0, 2 if level_only else 4, 0, 0)

    def result(msg):
        if msg.get_type() == "STATUSTEXT" and "calibration" in msg.text:
            print(msg.text)  # "Accel calibration done: x y z" or "... FAILED: why"
        return (msg.get_type() == "COMMAND_ACK" and msg.command == MAV.MAV_CMD_PREFLIGHT_CALIBRATION
                and msg.result != MAV.MAV_RESULT_IN_PROGRESS)

    ack = wait_until(m, result, "calibration result", 30)
    if ack.result != MAV.MAV_RESULT_ACCEPTED:
        raise RuntimeError(f"accel calibration refused or failed (MAV_RESULT {ack.result})")


def takeoff(m, alt_m: float = 10.0) -> None:
    """GUIDED, arm, NAV_TAKEOFF, wait until within 0.5 m of the altitude."""
    set_mode(m, "GUIDED")
    arm(m)
    reason = ""
    for _ in range(5):  # a refusal says why in a STATUSTEXT; the vehicle may still be settling
        m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                                0, 0, 0, 0, 0, 0, 0, alt_m)
        msg = wait_until(m, lambda msg: msg.get_type() == "COMMAND_ACK" and
                         msg.command == MAV.MAV_CMD_NAV_TAKEOFF, "takeoff ACK", 10)
        if msg.result != MAV.MAV_RESULT_ACCEPTED:
            text = m.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
            reason = text.text if text is not None else f"MAV_RESULT {msg.result}"
            if "already flying" in reason:
                break  # a re-sent take-off found the first one climbing after all
            continue
        try:  # accepted: like a ground station, re-send if it produced no climb
            wait_until(m, lambda msg: msg.get_type() == "GLOBAL_POSITION_INT" and
                       msg.relative_alt > 1000, "lift-off", 20)
            break
        except TimeoutError:
            reason = "accepted but no climb within 20 s"
    else:
        raise RuntimeError(f"takeoff failed: {reason}")
    # The seed's P-only vertical velocity loop climbs at ~0.3 m/s: allow 120 s of vehicle time.
    wait_until(m, lambda msg: msg.get_type() == "GLOBAL_POSITION_INT" and
               abs(msg.relative_alt / 1000.0 - alt_m) < 0.5, f"altitude {alt_m} m", 120)
    print(f"at {alt_m} m")


def goto_local(m, north_m: float, east_m: float, alt_m: float, tol_m: float = 1.0) -> None:
    """Position target in LOCAL_NED (origin = home) and wait until reached."""
    m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component,
                                             MAV.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                                             north_m, east_m, -alt_m, 0, 0, 0, 0, 0, 0, 0, 0)
    wait_until(m, lambda msg: msg.get_type() == "LOCAL_POSITION_NED" and
               math.dist((msg.x, msg.y, -msg.z), (north_m, east_m, alt_m)) < tol_m,
               f"position {north_m, east_m, alt_m}", 90)
    print(f"reached N {north_m} E {east_m} alt {alt_m}")


def square(m, side_m: float = 20.0, alt_m: float = 10.0) -> None:
    for n, e in ((side_m, 0), (side_m, side_m), (0, side_m), (0, 0)):
        goto_local(m, n, e, alt_m)


def upload_mission(m, items: list[tuple[float, float, float]], home) -> None:
    """Upload waypoints (lat, lon, alt above home) with home at seq 0, as MAVProxy does."""
    loader = mavwp.MAVWPLoader(target_system=m.target_system, target_component=m.target_component)
    frame = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    rows = [(MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_WAYPOINT, home[0], home[1], home[2])]
    rows += [(frame, MAV.MAV_CMD_NAV_WAYPOINT, lat, lon, alt) for lat, lon, alt in items]
    for seq, (fr, cmd, lat, lon, alt) in enumerate(rows):
        loader.add(MAV.MAVLink_mission_item_int_message(
            m.target_system, m.target_component, seq, fr, cmd, 0, 1, 0, 2.0, 0, math.nan,
            int(lat * 1e7), int(lon * 1e7), alt))
    m.mav.mission_count_send(m.target_system, m.target_component, loader.count(), MAV.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = recv(m, ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 10)
        if msg.get_type() == "MISSION_ACK":
            if msg.type != MAV.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission refused: result {msg.type}")
            print(f"mission of {loader.count()} items accepted")
            return
        m.mav.send(loader.wp(msg.seq))


def fly_mission(m, side_m: float = 30.0, alt_m: float = 15.0) -> None:
    pos = recv(m, ("GLOBAL_POSITION_INT",))
    home = recv(m, ("HOME_POSITION",))
    home_lla = (home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3)
    lat0, lon0 = pos.lat * 1e-7, pos.lon * 1e-7
    d_lat = side_m / 111_320.0
    d_lon = side_m / (111_320.0 * math.cos(math.radians(lat0)))
    upload_mission(m, [(lat0 + d_lat, lon0, alt_m), (lat0 + d_lat, lon0 + d_lon, alt_m),
                       (lat0, lon0, alt_m)], home_lla)
    set_mode(m, "AUTO")
    wait_until(m, lambda msg: msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq == 3,
               "last waypoint", 180)
    print("mission flown")
    set_mode(m, "GUIDED")


def tune(m, name: str, value: float) -> None:
    """Set a gain while flying; the vehicle echoes the value it now uses."""
    m.param_set_send(name, value, MAV.MAV_PARAM_TYPE_REAL32)
    # The echo comes within a tick; the timeout is for what this client has not read yet: at
    # a high speedup the backlog on a link can hold tens of seconds of vehicle time.
    msg = wait_until(m, lambda msg: msg.get_type() == "PARAM_VALUE" and msg.param_id == name,
                     f"PARAM_VALUE {name}", 60)
    print(f"{name} = {msg.param_value:g}")


def land(m) -> None:
    set_mode(m, "LAND")
    wait_until(m, lambda msg: msg.get_type() == "HEARTBEAT" and
               not msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, "disarm after landing", 120)
    print("landed and disarmed")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="udpin:0.0.0.0:14550", help="pymavlink address")
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("demo")
    sub.add_parser("calibrate").add_argument("--level", action="store_true", help="board level only (x/y)")
    sub.add_parser("takeoff").add_argument("--alt", type=float, default=10.0)
    sub.add_parser("square").add_argument("--side", type=float, default=20.0)
    sub.add_parser("mission")
    t = sub.add_parser("tune")
    t.add_argument("name")
    t.add_argument("value", type=float)
    sub.add_parser("land")
    args = p.parse_args(argv)
    m = connect(args.connect)
    if args.cmd == "demo":
        calibrate_accel(m)  # before arming: removes the accelerometer bias's tilt and heading error
        takeoff(m, 10.0)
        square(m, 20.0, 10.0)
        fly_mission(m)
        tune(m, "HCAS_KV_XY", -0.05)
        land(m)
    elif args.cmd == "calibrate":
        calibrate_accel(m, args.level)
    elif args.cmd == "takeoff":
        takeoff(m, args.alt)
    elif args.cmd == "square":
        square(m, args.side)
    elif args.cmd == "mission":
        fly_mission(m)
    elif args.cmd == "tune":
        tune(m, args.name, args.value)
    elif args.cmd == "land":
        land(m)
    return 0


if __name__ == "__main__":
    sys.exit(main())
