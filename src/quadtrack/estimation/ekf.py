"""The navigation filter: an error-state extended Kalman filter at the control rate.

Sources: J. Solà, *Quaternion kinematics for the error-state Kalman filter*, arXiv:1711.02508
(2017), Sections 5 and 7 (the filter, with the attitude error in the global frame, Sec. 7.2),
and PX4's EKF2 (docs.px4.io, "Using the ECL EKF"; ``src/modules/ekf2``): the IMU propagates, GPS
position and velocity, the barometer and a heading are fused one scalar at a time, each
innovation gated at 5 sigma (``EKF2_*_GATE``), and measurements that arrive late are fused
against the state of the time they were taken.

Nominal state (world frame, z up): position ``p``, velocity ``v``, attitude ``q`` (body to
world, ``w, x, y, z``), accelerometer bias ``b_a`` and gyro bias ``b_g`` (body). Error state
(15): ``dp, dv, dtheta, db_a, db_g`` with ``q_true = Exp(dtheta) (x) q`` (global error).
Per control period ``dt``, with the accelerometer's ``a_m`` and the gyro's ``w_m``:

- propagation (Solà (260), global form (7.2.2))::

      p <- p + v dt + 1/2 (R (a_m - b_a) - g e3) dt^2,   v <- v + (R (a_m - b_a) - g e3) dt,
      q <- q (x) Exp((w_m - b_g) dt),
      P <- F P F' + Q,  F = I + [[0, I, 0, 0, 0], [0, 0, -[R (a_m - b_a)]x, -R, 0],
                                 [0, 0, 0, 0, -R], 0, 0] dt,
      Q = diag((sigma_a dt)^2, (sigma_g dt)^2, w_a^2 dt, w_g^2 dt) on dv, dtheta, db_a, db_g;

- each fresh measurement, one scalar at a time (every one observes one error coordinate, so
  ``H`` is a row of the identity): GPS ``x, y`` (``dp_x, dp_y``), the barometer (``dp_z``), GPS
  velocity (``dv``), the INS attitude as the rotation ``Log(q_m (x) q^-1)`` (``dtheta``; with
  ``attitude = "heading"`` only its heading, as a magnetometer gives it); rejected when the
  innovation exceeds ``gate_sigma`` of its standard deviation;
- injection and reset (Solà (282)-(286), with ``G = I``).

**Latency** (PX4 EKF2's delayed horizon, simplified): a measurement taken ``L`` periods ago is
compared with the filter's estimate of that time, kept in the period's history ring together with
the corrections made since (``history + corrections now - corrections then``), and its
correction is applied now with the present covariance. PX4 runs the whole filter on the delayed
horizon and predicts forward to the present with an output observer; the two agree where the
error state changes little over the delay (0.1 s here). ``latency = "ignore"`` fuses every
measurement as if it were current (for comparison: it is worse, a test).

Outputs to the controller: position, velocity, attitude (ZYX Euler angles), the body rates
``w_m - b_g`` (as Euler-angle rates on the rigid body) and the specific force ``a_m - b_a``; the
covariance ``P`` is in the filter's state. The filter models the sensors with the figures of
``[sensors.*]`` (noise, the vibration, the bias walks), as a filter on a vehicle is tuned from
its datasheets; the true biases it does not know. With perfect sensors (``sensors.enabled =
false``, the paper) there is nothing to estimate: every controller reads the truth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from quadtrack import _validate as v
from quadtrack._jit import kernel
from quadtrack._math import quat_from_euler_zyx, quat_mul
from quadtrack.errors import InputError
from quadtrack.plant.rigid_body import euler_from_quaternion_into, euler_rates_into
from quadtrack.sensors.model import (
    N_CH,
    SC_GROUP,
    SENSORS,
    SS_FRESH,
    SS_SIZE,
    TRUTH_SIZE,
    SensorSettings,
    sensors_init,
    sensors_update,
)

__all__ = ["ESTIMATION_KINDS", "NAV_SIZE", "NV_SIZE", "RING_WIDTH", "EstimationSettings",
           "nav_output", "nav_step", "replay"]

#: What a controller flies on: ``"ekf"`` (this filter), ``"none"`` (the held raw measurements,
#: or its own observer), ``"auto"`` (its source's choice, ``ControllerSpec.navigation``).
ESTIMATION_KINDS = ("auto", "ekf", "none")
ATTITUDE_AIDS = ("ins", "heading")
LATENCY = ("compensate", "ignore")

# Packed configuration (``run.nav``).
NV_ON = 0  # 1: the controller flies on the filter
NV_COMPENSATE = 1  # 1: a late measurement is fused against the estimate of its time
NV_HEADING = 2  # 1: of the INS attitude only the heading is fused
NV_GATE = 3  # innovation gate [sigma]; 0: none
NV_SA = 4  # accelerometer white noise per sample (3) [m/s^2]
NV_SG = 7  # gyro white noise per sample (3) [rad/s]
NV_WA = 10  # accelerometer bias walk (3) [m/s^2/sqrt(s)]
NV_WG = 13  # gyro bias walk (3) [rad/s/sqrt(s)]
NV_P0 = 16  # initial sigma of position, velocity, attitude, accel bias, gyro bias (5)
NV_R = 21  # measurement sigma of channels 0..8 (GPS x, y, baro z, INS phi, theta, psi, GPS v)
NV_RESET = 30  # samples rejected in a row before a reset: GPS position, baro, GPS velocity, INS
NV_SIZE = 34

# The filter's state (``nav``, in the period's scratch).
N_P = 0  # position (3)
N_V = 3  # velocity (3)
N_Q = 6  # attitude quaternion w, x, y, z (4)
N_BA = 10  # accelerometer bias (3)
N_BG = 13  # gyro bias (3)
N_CP = 16  # corrections made so far: position (3), velocity (3), attitude (3)
N_CV = 19
N_CT = 22
N_DX = 25  # this period's error-state estimate (15)
N_ROT = 40  # the rotation matrix of q, row by row (9)
N_ROW = 49  # a row of P (15)
N_REJ = 64  # samples rejected in a row, per measured error coordinate dp, dv, dtheta (9)
N_COV = 73  # P, 15 x 15, row by row
N_TMP = N_COV + 225  # F P (15 x 15)
NAV_SIZE = N_TMP + 225
NX = 15

# The history ring's columns after the sensors' truth: the estimate of each instant less the
# corrections made up to it (position, velocity), its attitude and the attitude corrections.
R_P = TRUTH_SIZE
R_V = R_P + 3
R_Q = R_V + 3
R_CT = R_Q + 4
RING_WIDTH = R_CT + 3

_G_GPS, _G_BARO, _G_INS, _G_GPSV = (SENSORS.index(n) for n in
                                     ("gps_position", "baro", "ins", "gps_velocity"))


@dataclass(frozen=True, kw_only=True)
class EstimationSettings:
    """What each controller flies on, and the navigation filter's settings.

    Parameters
    ----------
    kind : {"auto", "ekf", "none"}
        For every controller: ``"auto"`` its source's choice (the baselines that assume a state
        estimate fly on the filter, RAS-BSC and ADRC on their own observers), ``"ekf"`` the
        filter, ``"none"`` the held raw measurements (or its own observer).
    controllers : mapping of str to str
        Per controller, overriding ``kind`` (``[estimation.controllers] PID = "none"``).
    attitude : {"ins", "heading"}
        The INS attitude fused whole, or only its heading (a vehicle with a magnetometer and no
        attitude sensor: roll and pitch then come from the IMU and GPS velocity alone).
    latency : {"compensate", "ignore"}
        A late measurement fused against the estimate of its time, or as if current.
    gate_sigma : float
        Innovation gate [standard deviations] (PX4 EKF2: 5); 0 fuses every sample.
    reset_after_s : float
        A measured coordinate whose every sample the gate rejected for this long is reset to
        the measurement (PX4 EKF2 resets after ``reset_timeout_max``, 7 s, of failed fusion: a
        filter that has drifted past its gate never recovers otherwise).
    initial_std : tuple of 5 floats
        Initial standard deviation of position [m], velocity [m/s], attitude [rad],
        accelerometer bias [m/s^2] and gyro bias [rad/s] (PX4: ``EKF2_ABIAS_INIT`` 0.2,
        ``EKF2_GBIAS_INIT`` 0.1).
    """

    kind: str = "auto"
    controllers: Mapping[str, str] = field(default_factory=dict)
    attitude: str = "ins"
    latency: str = "compensate"
    gate_sigma: float = 5.0
    reset_after_s: float = 1.0
    initial_std: tuple[float, float, float, float, float] = (0.5, 0.5, 0.05, 0.2, 0.1)

    def __post_init__(self) -> None:
        v.choice("kind", self.kind, ESTIMATION_KINDS)
        if not isinstance(self.controllers, Mapping):
            raise InputError("controllers", self.controllers,
                             "must be a table of controller = kind")
        for name, kind in self.controllers.items():
            v.choice(f"controllers.{name}", kind, ESTIMATION_KINDS)
        object.__setattr__(self, "controllers", dict(self.controllers))
        v.choice("attitude", self.attitude, ATTITUDE_AIDS)
        v.choice("latency", self.latency, LATENCY)
        object.__setattr__(self, "gate_sigma", v.nonnegative("gate_sigma", self.gate_sigma))
        object.__setattr__(self, "reset_after_s", v.positive("reset_after_s",
                                                             self.reset_after_s))
        object.__setattr__(self, "initial_std", v.vector("initial_std", self.initial_std, 5,
                                                         v.positive))

    def __hash__(self) -> int:
        return hash((self.kind, tuple(sorted(self.controllers.items())), self.attitude,
                     self.latency, self.gate_sigma, self.reset_after_s, self.initial_std))

    def kind_for(self, controller: str, default: str) -> str:
        """``"ekf"`` or ``"none"``: what ``controller`` (whose source's choice is ``default``)
        flies on."""
        kind = self.controllers.get(controller, self.kind)
        return default if kind == "auto" else kind

    def pack(self, sensors: SensorSettings, on: bool) -> np.ndarray:
        """The filter's configuration for the loop (``NV_*``); ``on``: the controller flies on
        it (never with perfect sensors)."""
        nv = np.zeros(NV_SIZE)
        nv[NV_ON] = 1.0 if (on and sensors.enabled) else 0.0
        nv[NV_COMPENSATE] = 1.0 if self.latency == "compensate" else 0.0
        nv[NV_HEADING] = 1.0 if self.attitude == "heading" else 0.0
        nv[NV_GATE] = self.gate_sigma
        for j in range(3):
            nv[NV_SA + j] = max(sensors.accel.sigma(j), 1e-3)
            nv[NV_SG + j] = max(sensors.gyro.sigma(j), 1e-5)
            nv[NV_WA + j] = max(sensors.accel.bias_walk[j], 1e-4)
            nv[NV_WG + j] = max(sensors.gyro.bias_walk[j], 1e-5)
        nv[NV_P0:NV_P0 + 5] = self.initial_std
        for name, chans in (("gps_position", (0, 1)), ("baro", (2,)), ("ins", (3, 4, 5)),
                            ("gps_velocity", (6, 7, 8))):
            spec = getattr(sensors, name)
            for j, c in enumerate(chans):
                nv[NV_R + c] = max(spec.sigma(j), 1e-4)
        for k, name in enumerate(("gps_position", "baro", "gps_velocity", "ins")):
            nv[NV_RESET + k] = max(1.0, math.ceil(self.reset_after_s
                                                  * getattr(sensors, name).rate_hz - 1e-9))
        return nv


# -- kernels ------------------------------------------------------------------------------------


@kernel(inline=True)
def _quat_exp(h0, h1, h2):
    """``Exp(h)`` of a small rotation vector (|h| << 1: to fourth order, then normalised by the
    caller)."""
    h2n = h0 * h0 + h1 * h1 + h2 * h2
    s = 0.5 - h2n / 48.0
    return 1.0 - h2n / 8.0, s * h0, s * h1, s * h2


@kernel(inline=True)
def _store_quat(nav, o, q0, q1, q2, q3):
    n = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    nav[o] = q0 * n
    nav[o + 1] = q1 * n
    nav[o + 2] = q2 * n
    nav[o + 3] = q3 * n


@kernel(inline=True)
def nav_init(nav, meas, cfg):
    """The filter started from the first measurement, with ``P = diag(initial_std^2)``."""
    for i in range(3):
        nav[N_P + i] = meas[i]
        nav[N_V + i] = meas[6 + i]
        nav[N_BA + i] = 0.0
        nav[N_BG + i] = 0.0
        nav[N_CP + i] = 0.0
        nav[N_CV + i] = 0.0
        nav[N_CT + i] = 0.0
    q0, q1, q2, q3 = quat_from_euler_zyx(meas[3], meas[4], meas[5])
    _store_quat(nav, N_Q, q0, q1, q2, q3)
    for i in range(NX * NX):
        nav[N_COV + i] = 0.0
    for i in range(9):
        nav[N_REJ + i] = 0.0
    for i in range(NX):
        nav[N_DX + i] = 0.0
        s = cfg[NV_P0 + i // 3]
        nav[N_COV + NX * i + i] = s * s


@kernel
def nav_predict(nav, meas, cfg, g, dt):
    """Propagation over one period with the IMU's sample (Solà (260), global error)."""
    ax = meas[12] - nav[N_BA]
    ay = meas[13] - nav[N_BA + 1]
    az = meas[14] - nav[N_BA + 2]
    q0, q1, q2, q3 = nav[N_Q], nav[N_Q + 1], nav[N_Q + 2], nav[N_Q + 3]
    r = nav[N_ROT:N_ROT + 9]
    r[0] = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    r[1] = 2.0 * (q1 * q2 - q0 * q3)
    r[2] = 2.0 * (q1 * q3 + q0 * q2)
    r[3] = 2.0 * (q1 * q2 + q0 * q3)
    r[4] = 1.0 - 2.0 * (q1 * q1 + q3 * q3)
    r[5] = 2.0 * (q2 * q3 - q0 * q1)
    r[6] = 2.0 * (q1 * q3 - q0 * q2)
    r[7] = 2.0 * (q2 * q3 + q0 * q1)
    r[8] = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    wx = r[0] * ax + r[1] * ay + r[2] * az  # R (a_m - b_a)
    wy = r[3] * ax + r[4] * ay + r[5] * az
    wz = r[6] * ax + r[7] * ay + r[8] * az
    acc0, acc1, acc2 = wx, wy, wz - g
    nav[N_P] += (nav[N_V] + 0.5 * acc0 * dt) * dt
    nav[N_P + 1] += (nav[N_V + 1] + 0.5 * acc1 * dt) * dt
    nav[N_P + 2] += (nav[N_V + 2] + 0.5 * acc2 * dt) * dt
    nav[N_V] += acc0 * dt
    nav[N_V + 1] += acc1 * dt
    nav[N_V + 2] += acc2 * dt
    d0, d1, d2, d3 = _quat_exp((meas[9] - nav[N_BG]) * dt, (meas[10] - nav[N_BG + 1]) * dt,
                               (meas[11] - nav[N_BG + 2]) * dt)
    p0, p1, p2, p3 = quat_mul(q0, q1, q2, q3, d0, d1, d2, d3)
    _store_quat(nav, N_Q, p0, p1, p2, p3)
    P = nav[N_COV:N_COV + NX * NX]
    A = nav[N_TMP:N_TMP + NX * NX]
    # A = F P, row block by row block
    for j in range(NX):
        for i in range(3):
            A[NX * i + j] = P[NX * i + j] + dt * P[NX * (3 + i) + j]
        t6, t7, t8 = P[NX * 6 + j], P[NX * 7 + j], P[NX * 8 + j]
        A[NX * 3 + j] = P[NX * 3 + j] + dt * (wz * t7 - wy * t8 - (
            r[0] * P[NX * 9 + j] + r[1] * P[NX * 10 + j] + r[2] * P[NX * 11 + j]))
        A[NX * 4 + j] = P[NX * 4 + j] + dt * (wx * t8 - wz * t6 - (
            r[3] * P[NX * 9 + j] + r[4] * P[NX * 10 + j] + r[5] * P[NX * 11 + j]))
        A[NX * 5 + j] = P[NX * 5 + j] + dt * (wy * t6 - wx * t7 - (
            r[6] * P[NX * 9 + j] + r[7] * P[NX * 10 + j] + r[8] * P[NX * 11 + j]))
        for i in range(3):
            A[NX * (6 + i) + j] = P[NX * (6 + i) + j] - dt * (
                r[3 * i] * P[NX * 12 + j] + r[3 * i + 1] * P[NX * 13 + j]
                + r[3 * i + 2] * P[NX * 14 + j])
        for i in range(9, NX):
            A[NX * i + j] = P[NX * i + j]
    # P = A F' (its upper triangle, mirrored), then Q
    for i in range(NX):
        a = NX * i
        u6, u7, u8 = A[a + 6], A[a + 7], A[a + 8]
        c3 = A[a + 3] + dt * (wz * u7 - wy * u8 - (r[0] * A[a + 9] + r[1] * A[a + 10]
                                                   + r[2] * A[a + 11]))
        c4 = A[a + 4] + dt * (wx * u8 - wz * u6 - (r[3] * A[a + 9] + r[4] * A[a + 10]
                                                   + r[5] * A[a + 11]))
        c5 = A[a + 5] + dt * (wy * u6 - wx * u7 - (r[6] * A[a + 9] + r[7] * A[a + 10]
                                                   + r[8] * A[a + 11]))
        for j in range(i, NX):
            if j < 3:
                val = A[a + j] + dt * A[a + 3 + j]
            elif j == 3:
                val = c3
            elif j == 4:
                val = c4
            elif j == 5:
                val = c5
            elif j < 9:
                m = 3 * (j - 6)
                val = A[a + j] - dt * (r[m] * A[a + 12] + r[m + 1] * A[a + 13]
                                       + r[m + 2] * A[a + 14])
            else:
                val = A[a + j]
            P[a + j] = val
            P[NX * j + i] = val
    for i in range(3):
        sa = cfg[NV_SA + i] * dt
        sg = cfg[NV_SG + i] * dt
        P[NX * (3 + i) + 3 + i] += sa * sa
        P[NX * (6 + i) + 6 + i] += sg * sg
        P[NX * (9 + i) + 9 + i] += cfg[NV_WA + i] * cfg[NV_WA + i] * dt
        P[NX * (12 + i) + 12 + i] += cfg[NV_WG + i] * cfg[NV_WG + i] * dt


@kernel
def _fuse(nav, j, residual, var, late, gate):
    """One scalar measurement of error coordinate ``j`` (``H = e_j``) with noise variance
    ``var``, taken ``late``'s worth of process noise ago: the Kalman update of ``dx`` and ``P``
    unless the innovation is past ``gate`` sigma; returns whether fused.

    A measurement of ``x_s`` with ``x_k = x_s + w`` (``Var w = late``) correlates with the
    present error by ``P_kj - late`` on its own coordinate: the gain and the reduction of
    ``P`` use that row (exact for one coordinate's random walk; the cross terms that the
    delay adds between coordinates are left out)."""
    P = nav[N_COV:N_COV + NX * NX]
    dx = nav[N_DX:N_DX + NX]
    row = nav[N_ROW:N_ROW + NX]
    pjj = max(P[NX * j + j] - late, 0.25 * P[NX * j + j])
    s = pjj + var
    nu = residual - dx[j]
    ok = gate <= 0.0 or nu * nu <= gate * gate * s
    if ok:
        inv = 1.0 / s
        for i in range(NX):
            row[i] = P[NX * j + i]
        row[j] = pjj
        for i in range(NX):
            ki = row[i] * inv
            dx[i] += ki * nu
            for m in range(i, NX):
                val = P[NX * i + m] - ki * row[m]
                P[NX * i + m] = val
                P[NX * m + i] = val
    return ok


@kernel(inline=True)
def _reset(nav, j, residual, var):
    """Error coordinate ``j`` set to the measurement (``dx_j`` its residual), uncorrelated, with
    the measurement's variance."""
    P = nav[N_COV:N_COV + NX * NX]
    nav[N_DX + j] = residual
    for i in range(NX):
        P[NX * j + i] = 0.0
        P[NX * i + j] = 0.0
    P[NX * j + j] = var


@kernel(inline=True)
def _measure(nav, j, residual, var, late, gate, limit):
    """:func:`_fuse` one sample of error coordinate ``j``; one the gate rejects counts, and
    ``limit`` rejected in a row reset the coordinate to the measurement (:func:`_reset`)."""
    if _fuse(nav, j, residual, var, late, gate):
        nav[N_REJ + j] = 0.0
    else:
        nav[N_REJ + j] += 1.0
        if nav[N_REJ + j] >= limit:
            nav[N_REJ + j] = 0.0
            _reset(nav, j, residual, var)


@kernel(inline=True)
def _delay(k, sc, g):
    """Group ``g``'s latency in periods, as the sensors apply it (no earlier than ``t = 0``)."""
    lat = int(sc[SC_GROUP + 4 * g + 1])
    if lat > k:
        lat = k
    return lat


@kernel
def nav_correct(k, nav, meas, ss, sc, cfg, ring, dt):
    """Fuse the measurements taken at this instant (each against the estimate of the time it
    was taken when ``latency = "compensate"``), then inject the error state and reset it.

    A measurement ``L`` periods old is compared with the estimate of its time but corrects the
    present state, which has since moved by the process noise of ``L`` periods (velocity
    ``L (sigma_a dt)^2``, position that integrated over the delay, attitude
    ``L (sigma_g dt)^2``): :func:`_fuse` takes it out of the correlation."""
    comp = cfg[NV_COMPENSATE] != 0.0
    gate = cfg[NV_GATE]
    ring_len = ring.shape[0]
    qv = (cfg[NV_SA] * dt) ** 2  # one period's velocity noise (the axes alike)
    if ss[SS_FRESH + _G_GPS] != 0.0:
        lat = _delay(k, sc, _G_GPS)
        row = (k - lat) % ring_len
        late = lat * qv * (lat * dt) ** 2 / 3.0 if comp else 0.0
        for i in range(2):
            ps = nav[N_P + i]
            if comp and lat > 0:
                ps = ring[row, R_P + i] + nav[N_CP + i]
            _measure(nav, i, meas[i] - ps, cfg[NV_R + i] ** 2, late, gate, cfg[NV_RESET])
    if ss[SS_FRESH + _G_BARO] != 0.0:
        lat = _delay(k, sc, _G_BARO)
        row = (k - lat) % ring_len
        late = lat * qv * (lat * dt) ** 2 / 3.0 if comp else 0.0
        ps = nav[N_P + 2]
        if comp and lat > 0:
            ps = ring[row, R_P + 2] + nav[N_CP + 2]
        _measure(nav, 2, meas[2] - ps, cfg[NV_R + 2] ** 2, late, gate, cfg[NV_RESET + 1])
    if ss[SS_FRESH + _G_GPSV] != 0.0:
        lat = _delay(k, sc, _G_GPSV)
        row = (k - lat) % ring_len
        late = lat * qv if comp else 0.0
        for i in range(3):
            vs = nav[N_V + i]
            if comp and lat > 0:
                vs = ring[row, R_V + i] + nav[N_CV + i]
            _measure(nav, 3 + i, meas[6 + i] - vs, cfg[NV_R + 6 + i] ** 2, late, gate,
                     cfg[NV_RESET + 2])
    if ss[SS_FRESH + _G_INS] != 0.0:
        lat = _delay(k, sc, _G_INS)
        row = (k - lat) % ring_len
        late = lat * (cfg[NV_SG] * dt) ** 2 if comp else 0.0
        s0, s1, s2, s3 = nav[N_Q], nav[N_Q + 1], nav[N_Q + 2], nav[N_Q + 3]
        if comp and lat > 0:  # Exp(C_now - C_then) (x) q_then
            e0, e1, e2, e3 = _quat_exp(nav[N_CT] - ring[row, R_CT],
                                       nav[N_CT + 1] - ring[row, R_CT + 1],
                                       nav[N_CT + 2] - ring[row, R_CT + 2])
            s0, s1, s2, s3 = quat_mul(e0, e1, e2, e3, ring[row, R_Q], ring[row, R_Q + 1],
                                       ring[row, R_Q + 2], ring[row, R_Q + 3])
        heading = cfg[NV_HEADING] != 0.0
        phi, theta = meas[3], meas[4]
        if heading:  # the estimate's own roll and pitch: the residual is about world z only
            r31 = 2.0 * (s1 * s3 - s0 * s2)
            phi = math.atan2(2.0 * (s2 * s3 + s0 * s1), 1.0 - 2.0 * (s1 * s1 + s2 * s2))
            theta = -math.asin(min(1.0, max(-1.0, r31)))
        m0, m1, m2, m3 = quat_from_euler_zyx(phi, theta, meas[5])
        e0, e1, e2, e3 = quat_mul(m0, m1, m2, m3, s0, -s1, -s2, -s3)  # q_m (x) q^-1
        sgn = 2.0 if e0 >= 0.0 else -2.0
        vrp = 0.5 * (cfg[NV_R + 3] ** 2 + cfg[NV_R + 4] ** 2)
        if not heading:
            _measure(nav, 6, sgn * e1, vrp, late, gate, cfg[NV_RESET + 3])
            _measure(nav, 7, sgn * e2, vrp, late, gate, cfg[NV_RESET + 3])
        _measure(nav, 8, sgn * e3, cfg[NV_R + 5] ** 2, late, gate, cfg[NV_RESET + 3])
    dx = nav[N_DX:N_DX + NX]
    for i in range(3):
        nav[N_P + i] += dx[i]
        nav[N_V + i] += dx[3 + i]
        nav[N_BA + i] += dx[9 + i]
        nav[N_BG + i] += dx[12 + i]
        nav[N_CP + i] += dx[i]
        nav[N_CV + i] += dx[3 + i]
        nav[N_CT + i] += dx[6 + i]
    e0, e1, e2, e3 = _quat_exp(dx[6], dx[7], dx[8])
    q0, q1, q2, q3 = quat_mul(e0, e1, e2, e3, nav[N_Q], nav[N_Q + 1], nav[N_Q + 2],
                               nav[N_Q + 3])
    _store_quat(nav, N_Q, q0, q1, q2, q3)
    for i in range(NX):
        dx[i] = 0.0


@kernel
def nav_step(k, nav, meas, ss, sc, cfg, ring, g, dt):
    """The filter at instant ``k``: started from the measurements at ``k = 0``, else propagated
    over the last period and corrected; its estimate kept in the history ring's row
    ``k % len``. ``meas``/``ss`` are the sensors' of this instant (``sensors_update``)."""
    if k == 0:
        nav_init(nav, meas, cfg)
    else:
        nav_predict(nav, meas, cfg, g, dt)
        nav_correct(k, nav, meas, ss, sc, cfg, ring, dt)
    row = k % ring.shape[0]
    for i in range(3):
        ring[row, R_P + i] = nav[N_P + i] - nav[N_CP + i]
        ring[row, R_V + i] = nav[N_V + i] - nav[N_CV + i]
        ring[row, R_CT + i] = nav[N_CT + i]
    for i in range(4):
        ring[row, R_Q + i] = nav[N_Q + i]


@kernel(inline=True)
def nav_output(nav, meas, rigid, y, rates, force):
    """What a controller flying on the filter reads: ``y = [p, Theta]``, ``rates = [v,
    Theta']`` (the gyro less its bias; Euler-angle rates on the rigid body, whose gyro measures
    body rates) and the specific force ``a_m - b_a`` into ``force[0:3]``."""
    for i in range(3):
        y[i] = nav[N_P + i]
        rates[i] = nav[N_V + i]
        force[i] = meas[12 + i] - nav[N_BA + i]
    euler_from_quaternion_into(nav[N_Q], nav[N_Q + 1], nav[N_Q + 2], nav[N_Q + 3], y, 3)
    w0 = meas[9] - nav[N_BG]
    w1 = meas[10] - nav[N_BG + 1]
    w2 = meas[11] - nav[N_BG + 2]
    if rigid:
        euler_rates_into(y[3], y[4], w0, w1, w2, rates, 3)
    else:
        rates[3] = w0
        rates[4] = w1
        rates[5] = w2


@kernel
def _replay(truth, g, dt, sc, noise, faults, cfg, ring, ss, meas, valid, nav, est, cov):
    n = truth.shape[0]
    ring_len = ring.shape[0]
    sensors_init(ss)
    for k in range(n):
        for i in range(TRUTH_SIZE):
            ring[k % ring_len, i] = truth[k, i]
        sensors_update(k, k * dt, ring, ring_len, sc, noise, faults, ss, meas, valid)
        nav_step(k, nav, meas, ss, sc, cfg, ring, g, dt)
        if est.shape[0] > 0:
            for i in range(16):
                est[k, i] = nav[i]
        if cov.shape[0] > 0:
            for i in range(NX * NX):
                cov[k, i] = nav[N_COV + i]


def replay(truth: np.ndarray, sensors: SensorSettings, estimation: EstimationSettings | None = None,
           *, dt: float, gravity: float = 9.81, keep: bool = True
           ) -> tuple[np.ndarray, np.ndarray]:
    """Fly the filter alone over a true trajectory, through the sensor models.

    Parameters
    ----------
    truth : array (n, 15)
        Per control instant: position, ZYX Euler angles, velocity (world), body rates and the
        body specific force (``sensors.model`` truth layout).
    sensors : SensorSettings
        The sensors (enabled), their noise seed and faults.
    estimation : EstimationSettings, optional
    dt : float
        Control period [s].
    gravity : float
    keep : bool
        Return the estimates and covariances (``False``: empty arrays; for timing the filter).

    Returns
    -------
    estimate : array (n, 16)
        ``p, v, q (w, x, y, z), b_a, b_g`` per instant.
    covariance : array (n, 15, 15)
        ``P`` of ``dp, dv, dtheta, db_a, db_g``.
    """
    truth = np.ascontiguousarray(truth, dtype=float)
    if truth.ndim != 2 or truth.shape[1] != TRUTH_SIZE:
        raise InputError("truth", truth.shape, f"must be (n, {TRUTH_SIZE})")
    est = estimation or EstimationSettings()
    sc, faults = sensors.pack(dt)
    n = truth.shape[0]
    ring = np.zeros((sensors.max_latency_steps(dt) + 1, RING_WIDTH))
    out_e = np.zeros((n if keep else 0, 16))
    out_c = np.zeros((n if keep else 0, NX * NX))
    _replay(truth, gravity, dt, sc, sensors.noise(n - 1), faults, est.pack(sensors, True), ring,
            np.zeros(SS_SIZE), np.zeros(N_CH), np.zeros(N_CH), np.zeros(NAV_SIZE), out_e, out_c)
    return out_e, out_c.reshape(-1, NX, NX)

