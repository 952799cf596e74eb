"""Attitude filter: Mahony-style complementary filter on a quaternion.

The gyro integrates the attitude; the accelerometer (gravity direction)
and the magnetometer (heading only) pull it back with proportional gains,
and an integral term estimates the gyro bias. Everything is plain float
arithmetic: for 3-vectors and quaternions that is several times faster in
CPython than numpy, and this runs at IMU rate at up to 100x real time.

Frames: the quaternion ``q = (w, x, y, z)`` rotates body vectors into NED
(``v_ned = R(q) v_body``); body is x forward, y right, z down. Rates in
rad/s, specific force in m/s^2, magnetic field in any consistent unit
(only its direction is used).
"""

from __future__ import annotations

import math

#: Standard gravity (m/s^2); what a level accelerometer at rest reads, negated.
GRAVITY_M_S2 = 9.80665


def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z), body to NED, of 3-2-1 Euler angles (rad)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """3-2-1 Euler angles (roll, pitch, yaw) in rad of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_to_dcm(q: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Row-major 3x3 rotation matrix body->NED (9 floats) of a unit quaternion."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )


def tilt_from_accel(fx: float, fy: float, fz: float) -> tuple[float, float]:
    """(roll, pitch) in rad from a specific force reading at rest (level reads (0, 0, -g))."""
    return math.atan2(-fy, -fz), math.atan2(fx, math.hypot(fy, fz))


class AttitudeFilter:
    """Mahony complementary filter with gyro-bias estimation.

    Parameters
    ----------
    kp_acc : float
        Accelerometer (tilt) correction gain, rad/s per rad of error.
        The tilt error decays with a time constant of about ``1/kp_acc`` s.
    ki : float
        Bias integral gain, rad/s^2 per rad; the bias settles in about
        ``kp/ki`` s.
    kp_mag : float
        Magnetometer (heading only) correction gain, rad/s per rad.
    declination_rad : float
        Magnetic declination, east positive: true heading of magnetic north.
    acc_tol : float
        Fractional departure of |specific force| from g at which the tilt
        correction has faded to zero (linear fade from full weight at g).
    bias_max_rad_s : float
        Bound on each axis of the bias estimate.
    bias_err_max_rad : float
        The bias integrates only while the total correction error is below
        this: a large error is a transient (wrong start, manoeuvre), not bias,
        and integrating it would wind the bias up and slow the recovery.
    """

    __slots__ = (
        "kp_acc", "ki", "kp_mag", "acc_tol", "bias_max_rad_s", "bias_err_max_rad",
        "_cdec", "_sdec", "_dec",
        "q", "bias", "rate", "acc_weight", "initialised",
    )

    def __init__(
        self,
        kp_acc: float = 1.0,
        ki: float = 0.05,
        kp_mag: float = 0.5,
        declination_rad: float = 0.0,
        acc_tol: float = 0.25,
        bias_max_rad_s: float = 0.0873,
        bias_err_max_rad: float = 0.05,
    ) -> None:
        self.kp_acc = float(kp_acc)
        self.ki = float(ki)
        self.kp_mag = float(kp_mag)
        self.acc_tol = float(acc_tol)
        self.bias_max_rad_s = float(bias_max_rad_s)
        self.bias_err_max_rad = float(bias_err_max_rad)
        self.set_declination(declination_rad)
        self.reset()

    def set_declination(self, declination_rad: float) -> None:
        """Set the magnetic declination (rad, east positive)."""
        self._dec = float(declination_rad)
        self._cdec = math.cos(self._dec)
        self._sdec = math.sin(self._dec)

    def reset(self) -> None:
        """Level, north, zero bias, not initialised."""
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.bias = (0.0, 0.0, 0.0)
        self.rate = (0.0, 0.0, 0.0)
        self.acc_weight = 0.0
        self.initialised = False

    def initialise(self, accel_body_m_s2, mag_body=None) -> None:
        """Set the attitude from one accelerometer (and magnetometer) sample.

        Roll and pitch from the gravity direction assuming the vehicle is not
        accelerating; yaw from the tilt-compensated magnetometer and the
        declination (0 when ``mag_body`` is None or not finite).
        """
        fx, fy, fz = (float(v) for v in accel_body_m_s2)
        if not math.isfinite(fx + fy + fz) or fx * fx + fy * fy + fz * fz < 1e-6:
            raise ValueError(f"initialise: accelerometer sample {accel_body_m_s2!r} is not usable")
        roll, pitch = tilt_from_accel(fx, fy, fz)
        yaw = 0.0
        if mag_body is not None:
            mx, my, mz = (float(v) for v in mag_body)
            if math.isfinite(mx + my + mz) and mx * mx + my * my + mz * mz > 0.0:
                r = quat_to_dcm(euler_to_quat(roll, pitch, 0.0))
                mn = r[0] * mx + r[1] * my + r[2] * mz
                me = r[3] * mx + r[4] * my + r[5] * mz
                yaw = self._dec - math.atan2(me, mn)
                yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        self.q = euler_to_quat(roll, pitch, yaw)
        self.initialised = True

    def update(
        self,
        gx: float, gy: float, gz: float,
        fx: float, fy: float, fz: float,
        mx: float, my: float, mz: float,
        dt: float,
        vbx: float = 0.0, vby: float = 0.0, vbz: float = 0.0,
        use_mag: bool = True,
        acc_scale: float = 1.0,
    ) -> None:
        """One filter step.

        Parameters
        ----------
        gx, gy, gz : float
            Measured body rates (rad/s), bias not removed.
        fx, fy, fz : float
            Measured specific force in body axes (m/s^2).
        mx, my, mz : float
            Measured magnetic field in body axes; ignored when ``use_mag`` is False.
        dt : float
            Step (s), already checked positive and bounded by the caller.
        vbx, vby, vbz : float
            Velocity in body axes (m/s) for centripetal compensation: in a
            steady turn the accelerometer reads ``omega x v - g_body``, so
            ``omega x v`` is removed before taking the gravity direction.
            Zeros disable it.
        use_mag : bool
            False: no heading (magnetometer) correction this step.
        acc_scale : float
            Multiplies the gravity (tilt) error, so both its proportional
            and its bias gain: 0 turns the gravity reference off (the
            estimator does so while GPS-aided tilt, :meth:`correct_tilt_ned`,
            is in use), a fraction slows it (coasting on a learnt bias).
        """
        w, x, y, z = self.q
        bx, by, bz = self.bias
        # Bias-corrected rate; the centripetal term uses it as well.
        rx, ry, rz = gx - bx, gy - by, gz - bz
        self.rate = (rx, ry, rz)
        # Rotation matrix rows needed below.
        xx, yy, zz = x * x, y * y, z * z
        r00 = 1.0 - 2.0 * (yy + zz)
        r01 = 2.0 * (x * y - w * z)
        r02 = 2.0 * (x * z + w * y)
        r10 = 2.0 * (x * y + w * z)
        r11 = 1.0 - 2.0 * (xx + zz)
        r12 = 2.0 * (y * z - w * x)
        r20 = 2.0 * (x * z - w * y)
        r21 = 2.0 * (y * z + w * x)
        r22 = 1.0 - 2.0 * (xx + yy)

        ex = ey = ez = 0.0
        # Tilt: remove centripetal acceleration, compare the gravity direction.
        ax = fx - (ry * vbz - rz * vby)
        ay = fy - (rz * vbx - rx * vbz)
        az = fz - (rx * vby - ry * vbx)
        an = math.sqrt(ax * ax + ay * ay + az * az)
        wgt = 0.0
        if acc_scale > 0.0 and an > 1e-3:
            wgt = 1.0 - abs(an - GRAVITY_M_S2) / (self.acc_tol * GRAVITY_M_S2)
            if wgt > 0.0:
                if wgt > 1.0:
                    wgt = 1.0
                wgt *= acc_scale
                inv = wgt / an
                ax *= inv
                ay *= inv
                az *= inv
                # Estimated direction of the measured (gravity-opposing) vector: R^T (0,0,-1).
                vx, vy, vz = -r20, -r21, -r22
                ex = ay * vz - az * vy
                ey = az * vx - ax * vz
                ez = ax * vy - ay * vx
            else:
                wgt = 0.0
        self.acc_weight = wgt
        cx, cy, cz = self.kp_acc * ex, self.kp_acc * ey, self.kp_acc * ez

        if use_mag:
            # Heading only: horizontal field in NED against the declination,
            # applied about the NED down axis so it cannot disturb the tilt.
            mn = r00 * mx + r01 * my + r02 * mz
            me = r10 * mx + r11 * my + r12 * mz
            if mn * mn + me * me > 1e-12:
                err = math.atan2(mn * self._sdec - me * self._cdec, mn * self._cdec + me * self._sdec)
                ux, uy, uz = err * r20, err * r21, err * r22  # R^T (0, 0, err)
                ex += ux
                ey += uy
                ez += uz
                k = self.kp_mag
                cx += k * ux
                cy += k * uy
                cz += k * uz

        emax = self.bias_err_max_rad
        if self.ki > 0.0 and ex * ex + ey * ey + ez * ez < emax * emax:
            kd = self.ki * dt
            lim = self.bias_max_rad_s
            bx -= kd * ex
            by -= kd * ey
            bz -= kd * ez
            bx = lim if bx > lim else (-lim if bx < -lim else bx)
            by = lim if by > lim else (-lim if by < -lim else by)
            bz = lim if bz > lim else (-lim if bz < -lim else bz)
            self.bias = (bx, by, bz)

        # Integrate q <- q * exp(0.5 * omega * dt), exactly for constant omega.
        ox, oy, oz = rx + cx, ry + cy, rz + cz
        n = math.sqrt(ox * ox + oy * oy + oz * oz)
        half = 0.5 * n * dt
        if half > 1e-9:
            s = math.sin(half) / n
            dw, dx, dy, dz = math.cos(half), ox * s, oy * s, oz * s
        else:
            hd = 0.5 * dt
            dw, dx, dy, dz = 1.0, ox * hd, oy * hd, oz * hd
        nw = w * dw - x * dx - y * dy - z * dz
        nx = w * dx + x * dw + y * dz - z * dy
        ny = w * dy - x * dz + y * dw + z * dx
        nz = w * dz + x * dy - y * dx + z * dw
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        if nw < 0.0:  # keep the scalar part positive (same rotation)
            inv = -inv
        self.q = (nw * inv, nx * inv, ny * inv, nz * inv)

    def correct_tilt_ned(self, err_n_rad: float, err_e_rad: float,
                         rate_n_rad_s: float = 0.0, rate_e_rad_s: float = 0.0,
                         err_d_rad: float = 0.0) -> None:
        """Remove a known tilt error and tilt-rate (gyro bias) error, given about NED north/east.

        ``err`` is the small rotation of the estimate relative to the truth
        (``R_est = (I + [err]x) R_true``), as a navigation filter finds it
        from the acceleration it leaks (``R_est f - R_true f = err x R f``);
        ``rate`` is how fast it grows, the gyro bias error rotated to NED.
        The estimate is rotated by ``-err`` at once and ``R^T rate`` is
        added to the bias estimate (bounded by ``bias_max_rad_s``).
        ``err_d_rad`` is a heading error (about NED down) removed the same way.
        """
        en, ee, ed = float(err_n_rad), float(err_e_rad), float(err_d_rad)
        wn, we = float(rate_n_rad_s), float(rate_e_rad_s)
        if not math.isfinite(en + ee + ed + wn + we):
            raise ValueError(f"correct_tilt_ned: non-finite input ({en}, {ee}, {ed}, {wn}, {we})")
        w, x, y, z = self.q
        if wn != 0.0 or we != 0.0:
            # R^T (wn, we, 0) uses the first two rows of R.
            r00, r01, r02, r10, r11, r12 = quat_to_dcm(self.q)[:6]
            lim = self.bias_max_rad_s
            b = (self.bias[0] + r00 * wn + r10 * we,
                 self.bias[1] + r01 * wn + r11 * we,
                 self.bias[2] + r02 * wn + r12 * we)
            self.bias = tuple(lim if v > lim else (-lim if v < -lim else v) for v in b)
        # q <- dq(-err) * q: a rotation about NED axes multiplies on the left.
        dx, dy, dz = -0.5 * en, -0.5 * ee, -0.5 * ed
        nw = w - dx * x - dy * y - dz * z
        nx = x + dx * w + dy * z - dz * y
        ny = y + dy * w + dz * x - dx * z
        nz = z + dz * w + dx * y - dy * x
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        if nw < 0.0:
            inv = -inv
        self.q = (nw * inv, nx * inv, ny * inv, nz * inv)

    def euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in rad, 3-2-1."""
        return quat_to_euler(self.q)

    def dcm(self) -> tuple[float, ...]:
        """Row-major body->NED rotation matrix (9 floats)."""
        return quat_to_dcm(self.q)
