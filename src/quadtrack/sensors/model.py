"""Sensors as Section 6.1 assumes them: GPS horizontal position, barometric altitude, INS attitude
(and, for the baselines that measure more, GPS velocity, gyro rates and the accelerometer).

Each sensor samples the true state at its own rate, ``latency`` seconds late (rounded to control
periods), adds white Gaussian noise (the sensor's and the airframe's vibration, added in
variance) and a bias (constant, or walking at the sensor's rate), and holds the sample until
the next one.
Faults: ``dropout`` (no new samples; the held value is flagged invalid and the ESO predicts
without that channel), ``freeze`` (the output stops changing but is still flagged valid - the
nasty case), ``bias_jump`` (a step in the bias). Noise comes from
``numpy.random.default_rng(seed)``.

Default figures (consumer-grade; sources in ``docs/realistic.md``):

=============  ========  ============================  ==========  =========
sensor         rate      noise (1 sigma)               latency     channels
=============  ========  ============================  ==========  =========
gps_position   10 Hz     0.1 m (x, y)                  0.10 s      x, y
baro           50 Hz     0.10 m                        0.02 s      z
ins            250 Hz    0.1 deg roll/pitch, 0.3 yaw   0.005 s     phi, theta, psi
gps_velocity   10 Hz     0.05 m/s                      0.10 s      vx, vy, vz
gyro           400 Hz    0.1 deg/s                     0.0025 s    body p, q, r
accel          400 Hz    0.1 m/s^2                     0.0025 s    body specific force
=============  ========  ============================  ==========  =========

The accelerometer measures the specific force ``R' (P'' + g e3)`` in body axes (on the ground,
the normal force too). The defaults above are generic; the F450 scenarios state an ICM-20602's
figures with the frame's vibration, biases and bias walks (``docs/estimation.md``). The
navigation filter propagates with the gyro and the accelerometer; INDI and PID's hover-thrust
estimator read the accelerometer too.

The noise is the sample-to-sample (white) part; a GPS's slowly wandering error (metres, minutes)
is better modelled as a ``bias``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack.errors import InputError

__all__ = ["FaultSpec", "SensorSettings", "SensorSpec"]

#: Sensor groups, in kernel order, with their channels (truth indices below).
SENSORS = ("gps_position", "baro", "ins", "gps_velocity", "gyro", "accel")
CHANNELS = {"gps_position": (0, 1), "baro": (2,), "ins": (3, 4, 5), "gps_velocity": (6, 7, 8),
            "gyro": (9, 10, 11), "accel": (12, 13, 14)}
# Truth vector: P (0:3), Theta (3:6), P' (6:9), body rates (9:12), body specific force (12:15).
T_P = 0
T_ATT = 3
T_V = 6
T_W = 9
T_F = 12
TRUTH_SIZE = 15
N_CH = 15
#: Channels drawn from the noise generator first, in the order of quadtrack 0.2 (so that adding
#: a sensor after them leaves the draws of these unchanged).
_N_CH_V02 = 12
FAULT_KINDS = ("dropout", "freeze", "bias_jump")

# Packed configuration ``sc``: per group (stride 4) then per channel (stride 2), then per
# channel the bias's random walk per sample.
SC_ENABLED = 0  # 1: sensor model on, 0: perfect measurement of every channel
SC_GROUP = 1  # per group: period [s], latency [steps], first channel, number of channels
SC_CH = SC_GROUP + 4 * len(SENSORS)  # per channel: sigma, bias
SC_WALK = SC_CH + 2 * N_CH  # per channel: bias_walk sqrt(period) (0: a constant bias)
SC_SIZE = SC_WALK + N_CH
# Fault table rows: group, kind, t_start, t_end, magnitude (3).
F_COLS = 7


@dataclass(frozen=True, kw_only=True)
class SensorSpec:
    """One sensor.

    Parameters
    ----------
    rate_hz : float
        Sampling rate [Hz]; each sample is held until the next.
    noise_std : tuple of 3 floats
        White-noise standard deviation per channel (only the sensor's channels are used; SI units,
        radians for angles).
    bias : tuple of 3 floats
        Constant offset per channel.
    latency_s : float
        Delay of every sample [s], rounded to whole control periods.
    bias_walk : tuple of 3 floats
        Random walk of the bias per channel [unit/sqrt(s)]: at every sample the bias moves by
        ``bias_walk sqrt(1 / rate_hz)`` times a standard-normal draw (a gyro's or an
        accelerometer's bias instability; a GPS's slow wander).
    vibration_std : tuple of 3 floats
        White noise the airframe's vibration adds per channel (1 sigma, after the sensor's
        anti-aliasing filter), on top of ``noise_std``: the two add in variance.
    """

    rate_hz: float = 10.0
    noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    latency_s: float = 0.0
    bias_walk: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vibration_std: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate_hz", v.positive("rate_hz", self.rate_hz))
        object.__setattr__(self, "noise_std", v.vector("noise_std", self.noise_std, 3,
                                                       v.nonnegative))
        object.__setattr__(self, "bias", v.vector("bias", self.bias, 3))
        object.__setattr__(self, "latency_s", v.nonnegative("latency_s", self.latency_s))
        object.__setattr__(self, "bias_walk", v.vector("bias_walk", self.bias_walk, 3,
                                                       v.nonnegative))
        object.__setattr__(self, "vibration_std", v.vector("vibration_std", self.vibration_std,
                                                           3, v.nonnegative))

    def sigma(self, j: int) -> float:
        """Standard deviation of channel ``j``'s white noise: the sensor's and the
        vibration's, added in variance."""
        return math.hypot(self.noise_std[j], self.vibration_std[j])


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """A sensor fault over ``[start, end)``.

    Parameters
    ----------
    sensor : str
        One of ``gps_position, baro, ins, gps_velocity, gyro, accel``.
    kind : {"dropout", "freeze", "bias_jump"}
    start, end : float
        Time window [s] (``bias_jump`` stays from ``start`` until ``end``).
    magnitude : tuple of 3 floats
        Bias step per channel (``bias_jump`` only).
    """

    sensor: str
    kind: str
    start: float
    end: float = math.inf
    magnitude: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        v.choice("sensor", self.sensor, SENSORS)
        v.choice("kind", self.kind, FAULT_KINDS)
        object.__setattr__(self, "start", v.nonnegative("start", self.start))
        end = v.real("end", self.end) if self.end is not None and self.end != math.inf \
            else math.inf
        if not end > self.start:
            raise InputError("end", self.end, f"must be after start ({self.start})")
        object.__setattr__(self, "end", end)
        object.__setattr__(self, "magnitude", v.vector("magnitude", self.magnitude, 3))


def _deg(x: float) -> float:
    return math.radians(x)


@dataclass(frozen=True, kw_only=True)
class SensorSettings:
    """The sensor suite; ``enabled = false`` measures every channel perfectly (the paper).

    Parameters
    ----------
    enabled : bool
    seed : int
        Seed of the noise generator.
    gps_position, baro, ins, gps_velocity, gyro, accel : SensorSpec
    faults : tuple of FaultSpec
    """

    enabled: bool = False
    seed: int = 0
    gps_position: SensorSpec = field(default_factory=lambda: SensorSpec(
        rate_hz=10.0, noise_std=(0.1, 0.1, 0.0), latency_s=0.1))
    baro: SensorSpec = field(default_factory=lambda: SensorSpec(
        rate_hz=50.0, noise_std=(0.1, 0.0, 0.0), latency_s=0.02))
    ins: SensorSpec = field(default_factory=lambda: SensorSpec(
        rate_hz=250.0, noise_std=(_deg(0.1), _deg(0.1), _deg(0.3)), latency_s=0.005))
    gps_velocity: SensorSpec = field(default_factory=lambda: SensorSpec(
        rate_hz=10.0, noise_std=(0.05, 0.05, 0.05), latency_s=0.1))
    gyro: SensorSpec = field(default_factory=lambda: SensorSpec(
        rate_hz=400.0, noise_std=(_deg(0.1), _deg(0.1), _deg(0.1)), latency_s=0.0025))
    accel: SensorSpec = field(default_factory=lambda: SensorSpec(
        rate_hz=400.0, noise_std=(0.1, 0.1, 0.1), latency_s=0.0025))
    faults: tuple[FaultSpec, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise InputError("enabled", self.enabled, "must be true or false")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError("seed", self.seed, "must be an integer >= 0")
        for name in SENSORS:
            if not isinstance(getattr(self, name), SensorSpec):
                raise InputError(name, getattr(self, name), "must be a sensor table")
        faults = tuple(self.faults or ())
        for i, f in enumerate(faults):
            if not isinstance(f, FaultSpec):
                raise InputError(f"faults[{i}]", f, "must be a fault table")
        object.__setattr__(self, "faults", faults)

    def pack(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(config, fault table)`` for the kernel at control period ``dt``."""
        sc = np.zeros(SC_SIZE)
        sc[SC_ENABLED] = 1.0 if self.enabled else 0.0
        for g, name in enumerate(SENSORS):
            spec: SensorSpec = getattr(self, name)
            sc[SC_GROUP + 4 * g] = 1.0 / spec.rate_hz
            sc[SC_GROUP + 4 * g + 1] = round(spec.latency_s / dt)
            sc[SC_GROUP + 4 * g + 2] = CHANNELS[name][0]
            sc[SC_GROUP + 4 * g + 3] = len(CHANNELS[name])
            for j, ch in enumerate(CHANNELS[name]):
                sc[SC_CH + 2 * ch] = spec.sigma(j)
                sc[SC_CH + 2 * ch + 1] = spec.bias[j]
                sc[SC_WALK + ch] = spec.bias_walk[j] * math.sqrt(1.0 / spec.rate_hz)
        ft = np.zeros((max(1, len(self.faults)), F_COLS))
        ft[:, 0] = -1  # unused row
        for i, f in enumerate(self.faults):
            ft[i] = (SENSORS.index(f.sensor), FAULT_KINDS.index(f.kind), f.start,
                     min(f.end, 1e300), *f.magnitude)
        return sc, ft

    @property
    def walks(self) -> bool:
        """Whether some sensor's bias walks (its draws then follow the white noise's)."""
        return self.enabled and any(any(getattr(self, n).bias_walk) for n in SENSORS)

    def noise(self, n_steps: int) -> np.ndarray:
        """Standard-normal draws, one per control instant and channel (``(n_steps + 1, 15)``,
        ``(n_steps + 1, 30)`` when a bias walks: the walks' draws follow); the first twelve
        channels are drawn first, as before the accelerometer existed."""
        if not self.enabled:
            return np.zeros((1, N_CH))
        rng = np.random.default_rng(self.seed)
        first = rng.standard_normal((n_steps + 1, _N_CH_V02))
        blocks = [first, rng.standard_normal((n_steps + 1, N_CH - _N_CH_V02))]
        if self.walks:
            blocks.append(rng.standard_normal((n_steps + 1, N_CH)))
        return np.hstack(blocks)

    def max_latency_steps(self, dt: float) -> int:
        """Longest latency in control periods."""
        return max(round(getattr(self, n).latency_s / dt) for n in SENSORS)


# Sensor state layout inside the scratch buffer (``ss``): per group next sample time, valid,
# fresh (a sample taken at this instant), then per channel the held value and the bias's walk.
SS_NEXT = 0
SS_VALID = len(SENSORS)
SS_FRESH = 2 * len(SENSORS)
SS_HELD = 3 * len(SENSORS)
SS_WALK = SS_HELD + N_CH
SS_SIZE = SS_WALK + N_CH


@kernel
def sensors_init(ss):
    for g in range(len(SENSORS)):
        ss[SS_NEXT + g] = 0.0
        ss[SS_VALID + g] = 0.0
        ss[SS_FRESH + g] = 0.0
    for c in range(N_CH):
        ss[SS_HELD + c] = 0.0
        ss[SS_WALK + c] = 0.0


@kernel
def sensors_update(k, t, ring, ring_len, sc, noise, faults, ss, meas, valid):
    """Sample every sensor that is due at instant ``k`` and write what the controller sees.

    ``ring`` (``ring_len`` rows, the true state of the last instants in its first
    ``TRUTH_SIZE`` columns; row ``k % ring_len`` is now) is the history. ``meas`` (``N_CH``)
    receives the held values, ``valid`` (``N_CH``) 1.0/0.0 per channel; ``ss[SS_FRESH + g]`` is
    1.0 where group ``g`` took a sample now (a frozen sensor's repeats its last value).
    """
    now = k % ring_len
    if sc[SC_ENABLED] == 0.0:
        for c in range(N_CH):
            meas[c] = ring[now, c]
            valid[c] = 1.0
        return
    for g in range(len(SENSORS)):
        c0 = int(sc[SC_GROUP + 4 * g + 2])
        nc = int(sc[SC_GROUP + 4 * g + 3])
        dropout = False
        frozen = False
        jump0 = 0.0
        jump1 = 0.0
        jump2 = 0.0
        for r in range(faults.shape[0]):
            if faults[r, 0] == g and t >= faults[r, 2] and t < faults[r, 3]:
                kind = faults[r, 1]
                if kind == 0:
                    dropout = True
                elif kind == 1:
                    frozen = True
                else:
                    jump0 += faults[r, 4]
                    jump1 += faults[r, 5]
                    jump2 += faults[r, 6]
        period = sc[SC_GROUP + 4 * g]
        ss[SS_FRESH + g] = 0.0
        if t + 1e-12 >= ss[SS_NEXT + g]:
            ss[SS_NEXT + g] += period
            if ss[SS_NEXT + g] < t:  # catch up after a long step
                ss[SS_NEXT + g] = t + period
            for j in range(nc):  # the bias walks at the sensor's rate
                c = c0 + j
                if sc[SC_WALK + c] != 0.0:
                    ss[SS_WALK + c] += sc[SC_WALK + c] * noise[k, N_CH + c]
            if not dropout:
                ss[SS_FRESH + g] = 1.0
            if not dropout and not frozen:
                lat = int(sc[SC_GROUP + 4 * g + 1])
                if lat > k:
                    lat = k
                row = (k - lat) % ring_len
                for j in range(nc):
                    c = c0 + j
                    jump = jump0 if j == 0 else (jump1 if j == 1 else jump2)
                    val = (ring[row, c] + sc[SC_CH + 2 * c + 1] + jump
                           + sc[SC_CH + 2 * c] * noise[k, c])
                    if sc[SC_WALK + c] != 0.0:
                        val += ss[SS_WALK + c]
                    ss[SS_HELD + c] = val
                ss[SS_VALID + g] = 1.0
        if dropout:
            ss[SS_VALID + g] = 0.0
        for j in range(nc):
            c = c0 + j
            meas[c] = ss[SS_HELD + c]
            valid[c] = ss[SS_VALID + g]
