"""The estimator's parameter table (ParamDef records; see docs/estimator.md)."""

from __future__ import annotations

from mavpilot.params import ParamDef

#: Bound of each EST_ACC_OFS_* (m/s^2): ~18 deg of tilt, far beyond a MEMS turn-on bias.
ACC_OFS_MAX_M_S2 = 3.0


def estimator_param_defs() -> list[ParamDef]:
    """Every parameter :class:`~mavpilot.estimation.Estimator` reads, with defaults and bounds."""
    return [
        ParamDef("EST_ATT_KP", 1.0, 0.0, 10.0, "rad/s/rad",
                 "Tilt correction gain from gravity (used while GPS-aided tilt is not)"),
        ParamDef("EST_ATT_KP_LOST", 0.1, 0.0, 10.0, "rad/s/rad",
                 "Tilt gain from gravity once GPS-aided tilt has been lost (gyro bias learnt)"),
        ParamDef("EST_TILT_AID", 2.0, 0.0, 2.0, "",
                 "GPS-aided tilt: 0 off (gravity), 1 when no airspeed (pitot vehicles keep gravity), 2 always"),
        ParamDef("EST_AID_YAW_W", 5.0, 0.0, 100.0, "",
                 "GPS-aided tilt: weight of heading against tilt when splitting the horizontal "
                 "acceleration error (a turn's horizontal specific force makes heading observable); 0 tilt only"),
        ParamDef("EST_TILT_NSE", 0.001, 1e-5, 0.1, "rad/s/rtHz",
                 "Process noise: tilt error random walk (GPS-aided tilt)"),
        ParamDef("EST_TILT_SIG0", 5.0, 0.1, 45.0, "deg",
                 "Tilt 1-sigma at start (GPS-aided tilt; the first attitude assumes no acceleration)"),
        ParamDef("EST_YAW_NSE", 0.02, 0.0, 1.0, "rad/s/rtHz",
                 "Process noise: heading error random walk as the horizontal specific force (a turn) "
                 "leaks it into the acceleration (GPS-aided tilt)"),
        ParamDef("EST_GBIAS_NSE", 2e-4, 0.0, 0.01, "rad/s/rtHz",
                 "Process noise: gyro bias random walk (GPS-aided tilt)"),
        ParamDef("EST_GBIAS_SIG", 1.0, 0.0, 10.0, "deg/s", "Gyro bias 1-sigma at start (GPS-aided tilt)"),
        ParamDef("EST_ATT_KI", 0.05, 0.0, 2.0, "rad/s^2/rad", "Gyro bias integral gain"),
        ParamDef("EST_MAG_KP", 0.5, 0.0, 10.0, "rad/s/rad", "Heading correction gain from the magnetometer"),
        ParamDef("EST_MAG_DEC", 12.5, -180.0, 180.0, "deg",
                 "Magnetic declination, east positive (default: the SITL home, CMAC, +12.5)"),
        ParamDef("EST_ACC_TOL", 0.25, 0.01, 2.0, "", "|f|/g departure at which tilt correction fades to 0"),
        ParamDef("EST_CENTRIP", 1.0, 0.0, 1.0, "", "1: remove omega x v from the accel before tilt correction"),
        ParamDef("EST_BIAS_MAX", 5.0, 0.0, 30.0, "deg/s", "Bound on each gyro bias estimate"),
        ParamDef("EST_ACC_NSE", 0.03, 0.01, 10.0, "m/s^2/rtHz", "Process noise: NED acceleration"),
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
        ParamDef("EST_ACC_OFS_X", 0.0, -ACC_OFS_MAX_M_S2, ACC_OFS_MAX_M_S2, "m/s^2",
                 "Accelerometer offset, body x, subtracted from every sample (set by the accel calibration)"),
        ParamDef("EST_ACC_OFS_Y", 0.0, -ACC_OFS_MAX_M_S2, ACC_OFS_MAX_M_S2, "m/s^2",
                 "Accelerometer offset, body y, subtracted from every sample (set by the accel calibration)"),
        ParamDef("EST_ACC_OFS_Z", 0.0, -ACC_OFS_MAX_M_S2, ACC_OFS_MAX_M_S2, "m/s^2",
                 "Accelerometer offset, body z, subtracted from every sample (set by the simple calibration)"),
        ParamDef("EST_CAL_T", 2.0, 0.5, 30.0, "s", "Accel calibration averaging time (simulation time)"),
        ParamDef("EST_CAL_ACC_SD", 0.1, 0.005, 2.0, "m/s^2",
                 "Accel calibration: largest per-axis accel standard deviation of a still vehicle"),
        ParamDef("EST_CAL_GYR_SD", 1.0, 0.05, 20.0, "deg/s",
                 "Accel calibration: largest per-axis gyro standard deviation of a still vehicle "
                 "(5x this body rate at the request: refused as moving)"),
    ]
