"""The estimator's parameter table (ParamDef records; see docs/estimator.md)."""

from __future__ import annotations

from mavpilot.params import ParamDef


def estimator_param_defs() -> list[ParamDef]:
    """Every parameter :class:`~mavpilot.estimation.Estimator` reads, with defaults and bounds."""
    return [
        ParamDef("EST_ATT_KP", 1.0, 0.0, 10.0, "rad/s/rad", "Tilt correction gain from the accelerometer"),
        ParamDef("EST_ATT_KI", 0.05, 0.0, 2.0, "rad/s^2/rad", "Gyro bias integral gain"),
        ParamDef("EST_MAG_KP", 0.5, 0.0, 10.0, "rad/s/rad", "Heading correction gain from the magnetometer"),
        ParamDef("EST_MAG_DEC", 12.5, -180.0, 180.0, "deg",
                 "Magnetic declination, east positive (default: the SITL home, CMAC, +12.5)"),
        ParamDef("EST_ACC_TOL", 0.25, 0.01, 2.0, "", "|f|/g departure at which tilt correction fades to 0"),
        ParamDef("EST_CENTRIP", 1.0, 0.0, 1.0, "", "1: remove omega x v from the accel before tilt correction"),
        ParamDef("EST_BIAS_MAX", 5.0, 0.0, 30.0, "deg/s", "Bound on each gyro bias estimate"),
        ParamDef("EST_ACC_NSE", 0.2, 0.01, 10.0, "m/s^2/rtHz", "Process noise: NED acceleration"),
        ParamDef("EST_ABIAS_NSE", 0.005, 0.0, 1.0, "m/s^3/rtHz", "Process noise: accel bias random walk"),
        ParamDef("EST_GPS_P_NSE", 1.0, 0.05, 50.0, "m", "GPS position sigma floor (eph/epv used when larger)"),
        ParamDef("EST_GPS_V_NSE", 0.2, 0.01, 10.0, "m/s", "GPS velocity sigma"),
        ParamDef("EST_BARO_NSE", 0.8, 0.01, 20.0, "m", "Baro altitude sigma"),
        ParamDef("EST_BARO_TAU", 20.0, 0.5, 600.0, "s", "Time constant aligning baro to GPS altitude"),
        ParamDef("EST_GATE_SIG", 5.0, 1.0, 100.0, "sigma", "Innovation gate (test ratio) for GPS and baro"),
        ParamDef("EST_GLITCH_T", 10.0, 0.5, 120.0, "s", "Persistent rejection time before reset to GPS"),
        ParamDef("EST_GPS_TOUT", 1.0, 0.2, 30.0, "s", "No 3D fix this long: position/velocity invalid"),
        ParamDef("EST_DR_V_NSE", 2.0, 0.1, 20.0, "m/s", "Airspeed dead-reckoning velocity sigma; see docs"),
        ParamDef("EST_WIND_TAU", 10.0, 0.5, 600.0, "s", "Wind estimate time constant (airspeed vehicles)"),
    ]
