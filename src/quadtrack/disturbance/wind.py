"""Wind: constant wind, discrete (1 - cosine) gusts and continuous Dryden turbulence.

Wind acts through drag: the plant sees the air-relative velocity ``P' - wind(t)``. The wind time
series is drawn once per run on the control grid (explicit seed) and interpolated linearly at the
RK4 nodes.

Dryden turbulence (MIL-HDBK-1797 forms) on the world axes, driven by white noise, with
``V = max(|constant wind|, min_airspeed)`` as the speed that advects the frozen turbulence::

    H_x(s) = sigma_x sqrt(2 L_x / (pi V)) / (1 + L_x s / V)
    H_y(s) = sigma_y sqrt(L_y / (pi V)) (1 + sqrt(3) L_y s / V) / (1 + L_y s / V)^2   (z alike)

:func:`dryden_low_altitude` gives MIL-HDBK-1797's low-altitude intensities and scales from the wind
speed at 20 ft and the altitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadtrack import _validate as v
from quadtrack.errors import InputError

__all__ = ["GustSpec", "TurbulenceSpec", "WindSettings", "dryden_low_altitude"]


@dataclass(frozen=True, kw_only=True)
class GustSpec:
    """A discrete gust ``w(t) = amplitude (1 - cos(2 pi (t - start)/duration)) / 2``.

    Parameters
    ----------
    start : float
        Onset [s].
    duration : float
        Length [s].
    amplitude : tuple of 3 floats
        Peak wind velocity added, world frame [m/s].
    """

    start: float
    duration: float
    amplitude: tuple[float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", v.nonnegative("start", self.start))
        object.__setattr__(self, "duration", v.positive("duration", self.duration))
        object.__setattr__(self, "amplitude", v.vector("amplitude", self.amplitude, 3))


@dataclass(frozen=True, kw_only=True)
class TurbulenceSpec:
    """Dryden turbulence.

    Parameters
    ----------
    sigma : tuple of 3 floats
        Intensities along world x, y, z [m/s].
    length_scale : tuple of 3 floats
        Scale lengths [m].
    min_airspeed : float
        Lower bound of the advection speed V [m/s].
    seed : int
        Seed of the white noise.
    """

    sigma: tuple[float, float, float] = (1.0, 1.0, 0.5)
    length_scale: tuple[float, float, float] = (60.0, 60.0, 10.0)
    min_airspeed: float = 1.0
    seed: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", v.vector("sigma", self.sigma, 3, v.nonnegative))
        object.__setattr__(self, "length_scale",
                           v.vector("length_scale", self.length_scale, 3, v.positive))
        object.__setattr__(self, "min_airspeed", v.positive("min_airspeed", self.min_airspeed))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError("seed", self.seed, "must be an integer >= 0")


def dryden_low_altitude(w20: float, altitude: float) -> tuple[tuple, tuple]:
    """MIL-HDBK-1797 low-altitude Dryden intensities and scale lengths.

    Parameters
    ----------
    w20 : float
        Mean wind speed at 20 ft (6.1 m) [m/s] (light turbulence: 7.7 m/s).
    altitude : float
        Height above ground [m], at least 3 m.

    Returns
    -------
    (sigma, length_scale)
        ``sigma = (sigma_u, sigma_u, sigma_w)`` [m/s], ``length_scale = (L_u, L_u, L_w)`` [m];
        ``sigma_w = 0.1 w20``, ``sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4``,
        ``L_w = h``, ``L_u = h / (0.177 + 0.000823 h)^1.2`` with ``h`` in feet.
    """
    h_ft = max(v.positive("altitude", altitude), 3.0) / 0.3048
    sw = 0.1 * v.nonnegative("w20", w20)
    su = sw / (0.177 + 0.000823 * h_ft) ** 0.4
    lw = h_ft * 0.3048
    lu = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048
    return (su, su, sw), (lu, lu, lw)


@dataclass(frozen=True, kw_only=True)
class WindSettings:
    """Wind field (world frame, z up).

    Parameters
    ----------
    constant : tuple of 3 floats
        Steady wind velocity [m/s].
    gusts : tuple of GustSpec
    turbulence : TurbulenceSpec or None
    oscillation : tuple of 3 floats
        Amplitude [m/s] of a sinusoidal part ``A sin(w t)`` on each axis (the "8.5 + 2.4 sin t"
        wind of the MPC comparison harnesses).
    oscillation_frequency : float
        Its angular frequency ``w`` [rad/s].
    """

    constant: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gusts: tuple[GustSpec, ...] = ()
    turbulence: TurbulenceSpec | None = None
    oscillation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    oscillation_frequency: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "constant", v.vector("constant", self.constant, 3))
        object.__setattr__(self, "oscillation", v.vector("oscillation", self.oscillation, 3))
        object.__setattr__(self, "oscillation_frequency",
                           v.nonnegative("oscillation_frequency", self.oscillation_frequency))
        gusts = tuple(self.gusts or ())
        for i, g in enumerate(gusts):
            if not isinstance(g, GustSpec):
                raise InputError(f"gusts[{i}]", g, "must be a gust table")
        object.__setattr__(self, "gusts", gusts)

    @property
    def calm(self) -> bool:
        """No wind at all."""
        return (not any(self.constant) and not self.gusts and self.turbulence is None
                and not any(self.oscillation))

    def series(self, t: np.ndarray) -> np.ndarray:
        """Wind velocity ``(len(t), 3)`` on the uniform grid ``t``."""
        t = np.asarray(t, dtype=float)
        w = np.tile(np.asarray(self.constant, dtype=float), (t.size, 1))
        if any(self.oscillation):
            w += np.sin(self.oscillation_frequency * t)[:, None] * np.asarray(self.oscillation)
        for g in self.gusts:
            s = np.clip((t - g.start) / g.duration, 0.0, 1.0)
            on = (t >= g.start) & (t <= g.start + g.duration)
            w += np.where(on, 0.5 * (1 - np.cos(2 * np.pi * s)), 0.0)[:, None] * np.asarray(
                g.amplitude)
        if self.turbulence is not None and t.size > 1:
            w += dryden_series(self.turbulence, t[1] - t[0], t.size,
                               float(np.linalg.norm(self.constant)))
        return w


def dryden_series(spec: TurbulenceSpec, dt: float, n: int, mean_speed: float) -> np.ndarray:
    """``n`` samples (step ``dt``) of Dryden turbulence on the three world axes."""
    from scipy.signal import cont2discrete, lfilter

    V = max(mean_speed, spec.min_airspeed)
    rng = np.random.default_rng(spec.seed)
    # The forms above shape a one-sided PSD sigma^2 (2 L / (pi V)) / (1 + (L w / V)^2) whose
    # integral over w >= 0 is sigma^2; they must be driven by white noise of intensity pi
    # (autocorrelation pi delta(tau)), i.e. samples of variance pi / dt.
    white = rng.standard_normal((n, 3)) * math.sqrt(math.pi / dt)
    out = np.empty((n, 3))
    for i in range(3):
        s, L = spec.sigma[i], spec.length_scale[i]
        tau = L / V
        if i == 0:
            num = [s * math.sqrt(2 * L / (math.pi * V))]
            den = [tau, 1.0]
        else:
            k = s * math.sqrt(L / (math.pi * V))
            num = [k * math.sqrt(3) * tau, k]
            den = [tau * tau, 2 * tau, 1.0]
        b, a, _ = cont2discrete((num, den), dt, method="bilinear")
        out[:, i] = lfilter(np.ravel(b), a, white[:, i])
    return out
