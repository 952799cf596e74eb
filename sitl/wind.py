"""Wind: constant wind, discrete 1-cosine gusts, random gusts, Dryden turbulence.

All seeded; the model is stepped once per plant step with
:meth:`WindModel.wind_ned_m_s`, which returns the air-mass velocity over
the ground (NED, m/s) at the vehicle.

Dryden turbulence follows MIL-F-8785C, low altitude (h < 1000 ft):
``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` (h in ft, clipped to
10..1000 ft), W20 = 15 / 30 / 45 kt for light / moderate / severe. Spectra:
u first order ``1 / (1 + tau s)``, v and w ``(1 + sqrt(3) tau s) / (1 + tau s)^2``
with ``tau = L / V``; each is discretised exactly (Van Loan) for the step in
units of tau and scaled to unit variance, then multiplied by sigma. Axes:
u along the mean wind (north when calm), v to its right, w down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.common import reject_unknown_options

FT_PER_M = 1.0 / 0.3048
KT_M_S = 0.514444
TURBULENCE_W20_KT = {"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}


class NormalStream:
    """Standard normal draws from one generator, pre-drawn in blocks.

    Deterministic: the k-th value is the same whatever the call pattern,
    and much cheaper per value than calling the generator each time.
    """

    __slots__ = ("_rng", "_buf", "_i", "_block")

    def __init__(self, rng: np.random.Generator, block: int = 4096) -> None:
        self._rng, self._block = rng, block
        self._buf: list[float] = []
        self._i = 0

    def take(self, n: int) -> list[float]:
        """The next ``n`` standard normal values."""
        if self._i + n > len(self._buf):
            self._buf = self._buf[self._i:] + self._rng.standard_normal(max(self._block, n)).tolist()
            self._i = 0
        out = self._buf[self._i:self._i + n]
        self._i += n
        return out


@dataclass(frozen=True)
class Gust:
    """A discrete 1-cosine gust: ``amplitude/2 (1 - cos(2 pi (t - start)/duration))``.

    ``direction_from_deg`` is where the gust blows from (0 = from north);
    ``down_m_s`` is an optional vertical amplitude (positive down).
    """

    start_s: float
    duration_s: float
    amplitude_m_s: float
    direction_from_deg: float = 0.0
    down_m_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError(f"gust duration_s must be > 0, got {self.duration_s}")


@dataclass(frozen=True)
class WindConfig:
    """Wind options (all off by default). See the module docstring.

    Attributes
    ----------
    speed_m_s, direction_from_deg : float
        Constant wind and where it blows from (deg from north).
    gusts : tuple of Gust
        Scheduled discrete gusts.
    gusts_max_m_s : float
        Random horizontal 1-cosine gusts "up to" this amplitude (0 = off):
        amplitude uniform in [0.25, 1] x max, direction uniform, duration
        uniform in ``gust_duration_s``, quiet gaps exponential with mean
        ``gust_interval_s``; one gust at a time.
    turbulence : str
        Dryden intensity: none, light, moderate, severe.
    turbulence_min_speed_m_s : float
        Floor on the speed that sets tau = L / V (a hovering vehicle sees
        turbulence carried by the mean wind, not by its airspeed).
    scale_below_60m : bool
        ArduPilot SITL's sqrt(alt / 60 m) scaling of mean wind and gusts.
    """

    speed_m_s: float = 0.0
    direction_from_deg: float = 0.0
    gusts: tuple[Gust, ...] = ()
    gusts_max_m_s: float = 0.0
    gust_interval_s: float = 8.0
    gust_duration_s: tuple[float, float] = (1.0, 4.0)
    turbulence: str = "none"
    turbulence_min_speed_m_s: float = 2.0
    scale_below_60m: bool = False

    def __post_init__(self) -> None:
        if self.turbulence not in TURBULENCE_W20_KT:
            raise ValueError(f"turbulence {self.turbulence!r} is not one of {tuple(TURBULENCE_W20_KT)}")
        for name in ("speed_m_s", "gusts_max_m_s", "turbulence_min_speed_m_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"WindConfig.{name} must be >= 0, got {getattr(self, name)}")
        lo, hi = self.gust_duration_s
        if not (0 < lo <= hi) or not self.gust_interval_s > 0:
            raise ValueError("gust_duration_s must be 0 < lo <= hi and gust_interval_s > 0")

    @classmethod
    def from_dict(cls, d: dict) -> "WindConfig":
        """Build from a plain dict (scenario files, CLI); unknown keys are an error."""
        reject_unknown_options(cls, d, "wind")
        d = dict(d)
        if "gusts" in d:
            d["gusts"] = tuple(g if isinstance(g, Gust) else Gust(**g) for g in d["gusts"])
        return cls(**d)


def dryden_sigma_length(alt_m: float, intensity: str) -> tuple[float, float, float, float]:
    """(sigma_uv, sigma_w, L_uv, L_w) in m/s and m, MIL-F-8785C low altitude."""
    h = min(max(alt_m * FT_PER_M, 10.0), 1000.0)
    k = 0.177 + 0.000823 * h
    sigma_w = 0.1 * TURBULENCE_W20_KT[intensity] * KT_M_S
    return sigma_w / k ** 0.4, sigma_w, h / k ** 1.2 / FT_PER_M, h / FT_PER_M


_R_GRID = 0.02  # log-spacing of the cached discretisations of the step ratio r


def _exp_moments(r: float) -> tuple[float, float, float]:
    """(I0, I1, I2), I_k = integral over [0, r] of tau^k e^(-2 tau)."""
    if r < 0.1:  # the series: the closed forms below cancel to nothing for small r
        out = []
        for k in range(3):
            term, total, n = r ** (k + 1), 0.0, 0
            while True:
                add = term / (n + k + 1)
                total += add
                if abs(add) < 1e-18 * abs(total):
                    break
                n += 1
                term *= -2.0 * r / n
            out.append(total)
        return out[0], out[1], out[2]
    e = math.exp(-2.0 * r)
    return (1.0 - e) / 2.0, (1.0 - e * (1.0 + 2.0 * r)) / 4.0, (1.0 - e * (1.0 + 2.0 * r + 2.0 * r * r)) / 4.0


def _second_order(r: float) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, float]]:
    """Exact discretisation of (1 + sqrt3 s)/(1 + s)^2 driven by unit white noise, step r (in tau).

    In closed form, in plain floats, so a seed gives the same turbulence to
    the last bit (LAPACK's results depend on array alignment). With
    A = [[0, 1], [-1, -2]] (a double pole at -1): Ad = e^(A r) =
    e^-r [[1 + r, r], [-r, 1 - r]]; the noise covariance Q = int_0^r
    e^(A t) B B^T e^(A^T t) dt with e^(A t) B = e^-t (t, 1 - t); L its
    Cholesky factor; C = (1, sqrt 3) gives unit stationary variance (P = I/4).
    """
    e = math.exp(-r)
    Ad = (e * (1.0 + r), e * r, -e * r, e * (1.0 - r))
    i0, i1, i2 = _exp_moments(r)
    q11, q12, q22 = i2, i1 - i2, i0 - 2.0 * i1 + i2
    l11 = math.sqrt(q11)
    l21 = q12 / l11
    l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
    return Ad, (l11, 0.0, l21, l22), (1.0, math.sqrt(3.0))


class WindModel:
    """Stateful wind at the vehicle. ``seed`` is an int, SeedSequence or Generator-free entropy."""

    def __init__(self, config: WindConfig | None = None, seed=0) -> None:
        self.config = config or WindConfig()
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        gust_ss, turb_ss = ss.spawn(2)  # append-only: never reorder
        self._gust_rng = np.random.default_rng(gust_ss)
        self._turb = NormalStream(np.random.default_rng(turb_ss))
        c = self.config
        d = math.radians(c.direction_from_deg)
        self._mean = (-c.speed_m_s * math.cos(d), -c.speed_m_s * math.sin(d))
        ax = d + math.pi if c.speed_m_s > 0 else 0.0  # along-wind axis (direction the air moves)
        self._axes = (math.cos(ax), math.sin(ax))
        self._su = 0.0
        self._sv = [0.0, 0.0]
        self._sw = [0.0, 0.0]
        self._cache: dict[float, tuple] = {}
        self._rand_gust: Gust | None = None
        self._rand_next_s = 0.0
        if c.gusts_max_m_s > 0:
            self._draw_random_gust(0.0)

    def _draw_random_gust(self, after_s: float) -> None:
        c, rng = self.config, self._gust_rng
        gap, dur, amp, dirn = rng.random(4).tolist()  # always 4 draws per gust: stable sequence
        start = after_s - c.gust_interval_s * math.log(1.0 - gap)
        lo, hi = c.gust_duration_s
        self._rand_gust = Gust(start, lo + (hi - lo) * dur, c.gusts_max_m_s * (0.25 + 0.75 * amp), 360.0 * dirn)

    def _so(self, r: float):
        # Beyond 20 tau the samples are independent: clamp.
        # A 2 % logarithmic grid keeps the cache small while airspeed wanders
        # (each new step ratio would otherwise cost a discretisation).
        k = round(math.log(max(min(r, 20.0), 1e-6)) / _R_GRID)
        m = self._cache.get(k)
        if m is None:
            m = self._cache[k] = _second_order(math.exp(k * _R_GRID))
        return m

    @staticmethod
    def _gust_ned(g: Gust, t_s: float) -> tuple[float, float, float]:
        if not (g.start_s <= t_s <= g.start_s + g.duration_s):
            return 0.0, 0.0, 0.0
        k = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t_s - g.start_s) / g.duration_s))
        d = math.radians(g.direction_from_deg)
        a = k * g.amplitude_m_s
        return -a * math.cos(d), -a * math.sin(d), k * g.down_m_s

    def wind_ned_m_s(self, t_s: float, pos_ned_m, dt_s: float, airspeed_m_s: float = 0.0) -> np.ndarray:
        """Wind at time ``t_s`` and position ``pos_ned_m``; advances turbulence by ``dt_s``.

        Parameters
        ----------
        t_s : float
            Simulation time (s); gust schedules are in this time.
        pos_ned_m : sequence of 3 floats
            Vehicle position, NED about home (m); height = -down.
        dt_s : float
            Time since the previous call (s), > 0.
        airspeed_m_s : float
            Vehicle airspeed (m/s), sets the Dryden time constants.
        """
        return np.array(self.wind_tuple(t_s, pos_ned_m, dt_s, airspeed_m_s))

    def wind_tuple(self, t_s: float, pos_ned_m, dt_s: float, airspeed_m_s: float = 0.0):
        """As :meth:`wind_ned_m_s`, returning a float tuple (hot loop)."""
        t, dt = float(t_s), float(dt_s)
        if not (math.isfinite(t) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"t_s must be finite and dt_s > 0, got t_s={t_s!r}, dt_s={dt_s!r}")
        alt = -float(pos_ned_m[2])
        if not math.isfinite(alt):
            raise ValueError(f"pos_ned_m must be finite, got {pos_ned_m!r}")
        c = self.config
        n, e, d = self._mean[0], self._mean[1], 0.0
        for g in c.gusts:
            gn, ge, gd = self._gust_ned(g, t)
            n, e, d = n + gn, e + ge, d + gd
        if c.gusts_max_m_s > 0:
            while t > self._rand_gust.start_s + self._rand_gust.duration_s:
                self._draw_random_gust(self._rand_gust.start_s + self._rand_gust.duration_s)
            gn, ge, gd = self._gust_ned(self._rand_gust, t)
            n, e, d = n + gn, e + ge, d + gd
        if c.scale_below_60m and alt < 60.0:
            k = math.sqrt(max(alt, 0.0) / 60.0)
            n, e, d = n * k, e * k, d * k
        if c.turbulence != "none":
            tn, te, td = self._turbulence(alt, dt, float(airspeed_m_s))
            n, e, d = n + tn, e + te, d + td
        return n, e, d

    def _turbulence(self, alt_m: float, dt: float, airspeed: float) -> tuple[float, float, float]:
        c = self.config
        s_uv, s_w, l_uv, l_w = dryden_sigma_length(alt_m, c.turbulence)
        V = max(airspeed if math.isfinite(airspeed) else 0.0, c.speed_m_s, c.turbulence_min_speed_m_s)
        nu, nv0, nv1, nw0, nw1 = self._turb.take(5)
        a = math.exp(-dt * V / l_uv)
        self._su = a * self._su + math.sqrt(1.0 - a * a) * nu
        out = []
        for x, r, (m0, m1) in ((self._sv, dt * V / l_uv, (nv0, nv1)), (self._sw, dt * V / l_w, (nw0, nw1))):
            Ad, L, C = self._so(r)
            x0 = Ad[0] * x[0] + Ad[1] * x[1] + L[0] * m0 + L[1] * m1
            x1 = Ad[2] * x[0] + Ad[3] * x[1] + L[2] * m0 + L[3] * m1
            x[0], x[1] = x0, x1
            out.append(C[0] * x0 + C[1] * x1)
        u, v, w = s_uv * self._su, s_uv * out[0], s_w * out[1]
        ca, sa = self._axes
        return u * ca - v * sa, u * sa + v * ca, w
