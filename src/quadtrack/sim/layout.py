"""Column layout of a recorded closed-loop run (one row per recorded control instant).

Units: SI and radians. Frames: world z-up; ``phi, theta, psi`` are ZYX Euler angles; ``*_dot``
their rates. ``u*_cmd`` is the commanded input, ``u*`` the applied one (after saturation);
``dF_*`` is ``sat(F) - F`` [m/s^2], ``dU2_*`` is ``sat(U2) - U2`` [N]; ``X3_*`` and ``X6_*`` are
the true lumped disturbances the ESO estimates as ``est_X3_*`` and ``est_X6_*``; ``F1..F4`` are
the rotor forces (the actual rotor thrusts ``k_f Omega^2`` with rotor actuation, otherwise the
inverse of eq. (1) of the applied input); ``meas_*`` is what the sensors delivered; ``tilt`` the
angle of the body z-axis from the vertical.
"""

from __future__ import annotations

from quadtrack.observer.eso import ESO_NAMES

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz",
               "phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot")

COLUMNS: tuple[str, ...] = (
    "t",
    *STATE_NAMES,
    "x_ref", "y_ref", "z_ref", "psi_ref", "phi_des", "theta_des",
    *ESO_NAMES,
    "u1_cmd", "u2_cmd", "u3_cmd", "u4_cmd",
    "u1", "u2", "u3", "u4",
    "dF_x", "dF_y", "dF_z", "dU2_u2", "dU2_u3", "dU2_u4",
    "zeta1_x", "zeta1_y", "zeta1_z", "zeta2_phi", "zeta2_theta", "zeta2_psi",
    "X3_x", "X3_y", "X3_z", "X6_phi", "X6_theta", "X6_psi",
    "F1", "F2", "F3", "F4",
    "meas_x", "meas_y", "meas_z", "meas_phi", "meas_theta", "meas_psi",
    "wind_x", "wind_y", "wind_z",
    "rotor_speed_1", "rotor_speed_2", "rotor_speed_3", "rotor_speed_4",
    "tilt",
)

_UNITS_IN_ORDER = (
    ["s"]
    + ["m"] * 3 + ["m/s"] * 3 + ["rad"] * 3 + ["rad/s"] * 3
    + ["m"] * 3 + ["rad"] * 3
    + ["m"] * 3 + ["m/s"] * 3 + ["m/s^2"] * 3 + ["rad"] * 3 + ["rad/s"] * 3 + ["rad/s^2"] * 3
    + ["N"] * 8
    + ["m/s^2"] * 3 + ["N"] * 3
    + ["m/s"] * 3 + ["rad/s"] * 3
    + ["m/s^2"] * 3 + ["rad/s^2"] * 3
    + ["N"] * 4
    + ["m"] * 3 + ["rad"] * 3
    + ["m/s"] * 3
    + ["rad/s"] * 4
    + ["rad"]
)
#: Unit of every column.
UNITS: dict[str, str] = dict(zip(COLUMNS, _UNITS_IN_ORDER, strict=True))

C_T = 0
C_STATE = 1  # 12
C_REF = 13  # x_ref, y_ref, z_ref, psi_ref
C_ATT_DES = 17  # phi_des, theta_des
C_ESO = 19  # 18
C_UCMD = 37  # 4
C_UAPP = 41  # 4
C_DIAG = 45  # 12: the controller's declared diagnostics (RAS-BSC's names in COLUMNS)
N_DIAG = 12
C_DF = 45  # 3
C_DU2 = 48  # 3
C_ZETA1 = 51  # 3
C_ZETA2 = 54  # 3
C_X3 = 57  # 3
C_X6 = 60  # 3
C_ROTOR = 63  # 4
C_MEAS = 67  # 6: position and attitude as the sensors deliver them
C_WIND = 73  # 3
C_OMEGA = 76  # 4: rotor speeds (rigid body with rotor actuation)
C_TILT = 80  # angle of the body z-axis from the vertical
N_COLUMNS = 81

assert len(COLUMNS) == N_COLUMNS
assert COLUMNS[C_STATE] == "x" and COLUMNS[C_REF] == "x_ref" and COLUMNS[C_ESO] == "est_x"
assert COLUMNS[C_UCMD] == "u1_cmd" and COLUMNS[C_UAPP] == "u1" and COLUMNS[C_DF] == "dF_x"
assert COLUMNS[C_ZETA1] == "zeta1_x" and COLUMNS[C_X3] == "X3_x" and COLUMNS[C_ROTOR] == "F1"
assert COLUMNS[C_MEAS] == "meas_x" and COLUMNS[C_OMEGA] == "rotor_speed_1"
assert COLUMNS[C_TILT] == "tilt"


def controller_columns(diagnostics: tuple[tuple[str, str], ...]) -> tuple[str, ...]:
    """``COLUMNS`` with the diagnostic block named for a controller's ``(name, unit)``
    diagnostics (slots it does not use are ``diag_<k>`` and stay zero)."""
    names = [d[0] for d in diagnostics] + [f"diag_{k}" for k in range(len(diagnostics), N_DIAG)]
    return COLUMNS[:C_DIAG] + tuple(names) + COLUMNS[C_DIAG + N_DIAG:]


def controller_units(diagnostics: tuple[tuple[str, str], ...]) -> dict[str, str]:
    """The unit of every column of :func:`controller_columns`."""
    cols = controller_columns(diagnostics)
    units = [UNITS[c] for c in COLUMNS[:C_DIAG]] + [d[1] for d in diagnostics] + [""] * (
        N_DIAG - len(diagnostics)) + [UNITS[c] for c in COLUMNS[C_DIAG + N_DIAG:]]
    return dict(zip(cols, units, strict=True))
