"""The GPS half of :class:`~mavpilot.estimation.Estimator`: gating, resets, tilt aiding, wind.

A mixin, not a separate object: it shares the estimator's state (the
navigation filter, the gates, the timers) and exists only to keep each
file readable. ``Estimator`` sets every attribute used here in its
``reset``/``_load_params``. See docs/estimator.md ("GPS glitches and loss",
"GPS-aided tilt").
"""

from __future__ import annotations

import math

from mavpilot.navigation.geodesy import GeoOrigin, lla_to_ned
from mavpilot.topics import GpsSample

from .attitude import GRAVITY_M_S2


def _floats3(v) -> tuple[float, float, float]:
    try:
        a, b, c = v.tolist()  # ndarray: native floats, far cheaper than np.float64 math
    except AttributeError:
        a, b, c = v
    return float(a), float(b), float(c)


class GpsFusion:
    """GPS fix fusion for the estimator (mixin; see the module docstring)."""

    def update_gps(self, sample: GpsSample) -> None:
        """Fuse one GPS fix. Fixes below 3D or with non-finite position are ignored
        (the loss timeout then runs); each stream is gated separately."""
        if not isinstance(sample, GpsSample):
            raise TypeError(f"update_gps needs a GpsSample, got {type(sample).__name__}")
        lat, lon, alt = float(sample.lat_deg), float(sample.lon_deg), float(sample.alt_m)
        if sample.fix_type < 3 or not math.isfinite(lat + lon + alt):
            return
        t = sample.timestamp_us
        self._cache = None
        if self._origin is None:
            self._origin = GeoOrigin(lat, lon, alt)
            self._ref_alt_m = alt
        pn, pe, pd = lla_to_ned(lat, lon, alt, self._origin).tolist()
        vn, ve, vd = _floats3(sample.vel_ned_m_s)
        vel_ok = math.isfinite(vn + ve + vd)
        eph = float(sample.eph_m)
        epv = float(sample.epv_m)
        sig_h = max(self._gps_p_nse, eph if math.isfinite(eph) else 0.0)
        sig_v = max(self._gps_p_nse, epv if math.isfinite(epv) else 0.0)
        r_pos, r_alt, r_vel = sig_h * sig_h, sig_v * sig_v, self._r_vel
        nav = self.nav
        gate = self._gate

        if not self._have_fix or t - self._last_fix_us > self._tout_us:
            # First fix, or back after a loss: take GPS as it is (the gate is meaningless now).
            if self._have_fix:
                self._recoveries += 1
                self._last_reset_us = t
            else:
                if math.isfinite(self._baro_m):  # align baro with GPS at the first fix
                    self._baro_offset_m = self._baro_m - alt
                    self._baro_aligned = True
                    nav.reset_d(0, pd, self._r_baro)
                else:
                    nav.reset_d(0, pd, r_alt)
            nav.reset_ne(0, pn, pe, r_pos)
            if vel_ok:
                nav.reset_ne(1, vn, ve, r_vel)
                nav.reset_d(1, vd, r_vel)
            self._have_fix = True
            self._last_fix_us = self._last_alt_us = t
            self._dr_active = False
            for g in (self._g_pos, self._g_vel, self._g_alt):
                g.accept()
            return
        self._last_fix_us = t
        self._dr_active = False

        if self._aiding_tilt() and self._fd_t > 0.0:
            # the horizontal specific force of this interval sets how much heading leaks (a turn)
            sn, se, _ = self._f_dt
            nav.set_noise(*self._nav_noise(math.hypot(sn, se) / self._fd_t))
        vel_fused = False
        if vel_ok:
            if nav.ne_test(1, vn, ve, r_vel) <= gate and nav.d_test(1, vd, r_vel) <= gate:
                nav.fuse_ne(1, vn, ve, r_vel)
                nav.fuse_d(1, vd, r_vel)
                self._g_vel.accept()
                self._update_wind(vn, ve, t)
                vel_fused = True
            elif self._g_vel.reject(t, self._glitch_us):
                nav.reset_ne(1, vn, ve, r_vel)
                nav.reset_d(1, vd, r_vel)
                self._count_reset(t)

        if nav.ne_test(0, pn, pe, r_pos) <= gate:
            nav.fuse_ne(0, pn, pe, r_pos)
            self._g_pos.accept()
        elif self._g_pos.reject(t, self._glitch_us):
            nav.reset_ne(0, pn, pe, r_pos)
            self._count_reset(t)

        if vel_fused and self._aiding_tilt():
            self._aid_tilt()

        # GPS altitude only trims the baro offset (complementary: baro short term, GPS long term).
        if math.isfinite(self._baro_m):
            innov = pd - nav.x_d[0]
            if nav.d_test(0, pd, r_alt) <= gate:
                k = min(1.0, (t - self._last_alt_us) * 1e-6 / self._baro_tau_s)
                self._baro_offset_m += k * innov
                self._g_alt.accept()
            elif self._g_alt.reject(t, self._glitch_us):
                self._baro_offset_m += innov
                nav.reset_d(0, pd, r_alt)
                self._count_reset(t)
            self._last_alt_us = t
        else:
            nav.fuse_d(0, pd, r_alt)

    def _aiding_tilt(self) -> bool:
        """GPS-aided tilt in use (given GPS): EST_TILT_AID 2, or 1 without a pitot reading."""
        return self._tilt_aid_mode >= 2 or (self._tilt_aid_mode == 1 and not self._airspeed > 3.0)

    def _aid_tilt(self) -> None:
        """Move the horizontal acceleration bias the GPS revealed into the attitude.

        A tilt error ``e`` (NED) leaks ``e x R f`` into the NED acceleration;
        with R f mostly down (``f_d`` < 0, about -g in hover and wings-level
        flight, more in a turn or pull-up) that is ``(e_e f_d, -e_n f_d)``
        North/East, which the navigation filter has estimated as its bias.
        Unlike the gravity reference this holds while the vehicle
        accelerates: GPS velocity tells what the acceleration really was.
        In a banked turn the horizontal force leaks a heading error as well;
        ``EST_AID_YAW_W`` splits ``b`` between tilt and heading (docs/estimator.md).
        """
        n = self._fd_t
        if n > 0.0:
            f_n, f_e, f_d = (v / n for v in self._f_dt)
        else:
            f_n, f_e, f_d = 0.0, 0.0, -GRAVITY_M_S2
        self._f_dt = (0.0, 0.0, 0.0)
        self._fd_t = 0.0
        if f_d > -0.5 * GRAVITY_M_S2:  # no usable lever (free fall, inverted): leave it to the bias
            return
        b_n, b_e, c_n, c_e = self.nav.take_bias_ne()
        # b = H e with H = [[0, f_d, -f_e], [-f_d, 0, f_n]]: a heading error leaks through the
        # horizontal specific force (a banked turn). Weighted minimum-norm split,
        # e = W H^T (H W H^T)^-1 b, W = diag(1, 1, w): w = 0 is tilt only.
        w = self._aid_yaw_w
        f_h = math.hypot(f_n, f_e)
        if f_h > 0.0:
            # Less than a tilt error could fake (EST_TILT_SIG0 of g) says nothing about heading.
            s = max(0.0, f_h - self._f_h_dead) / f_h
            f_n, f_e = s * f_n, s * f_e
        a00 = f_d * f_d + w * f_e * f_e
        a11 = f_d * f_d + w * f_n * f_n
        a01 = -w * f_e * f_n
        det = a00 * a11 - a01 * a01
        y_n = (a11 * b_n - a01 * b_e) / det
        y_e = (a00 * b_e - a01 * b_n) / det
        self.att.correct_tilt_ned(-f_d * y_e, f_d * y_n, -c_e / f_d, c_n / f_d,
                                  w * (f_n * y_e - f_e * y_n))
        self._r = self.att.dcm()
        self._tilt_aided = True

    def _count_reset(self, t: int) -> None:
        self._resets += 1
        self._last_reset_us = t

    def _update_wind(self, vn: float, ve: float, t: int) -> None:
        a = self._airspeed
        if not a > 1.0:
            return
        r = self._r
        k = min(1.0, 0.2 / self._wind_tau_s)  # GPS at ~5 Hz; exactness is not needed here
        wn, we = self._wind_ne
        self._wind_ne = (wn + k * (vn - a * r[0] - wn), we + k * (ve - a * r[3] - we))
