"""One control period of actuation: the commanded input becomes the applied one, reported both.

Per-channel saturation (eqs. (3)-(4)) or rotor-level allocation within ``[0, Fmax]`` (with the
rotor speed commands when the plant has motor states). A non-finite command is never applied.
The compiled loop and the Python-driven loop both call :func:`actuate_into`.
"""

from __future__ import annotations

from quadtrack._jit import kernel
from quadtrack.actuation.rotors import (
    AC_DESAT,
    AC_FMAX,
    AC_KF,
    AC_KIND,
    ACT_ROTORS,
    allocate_into,
    applied_inputs_into,
    rotor_speed_commands_into,
)
from quadtrack.actuation.saturation import saturate_into

__all__: list[str] = []


@kernel(inline=True)
def actuate_into(u_cmd, finite, ac, umax_plant, rotor_states, F_alloc, u_app, u_plant):
    """``u_app`` (what the actuation applied: with rotors, eq. (1) of the allocated forces, a
    channel they deliver reported as its command, ``rotors.applied_inputs_into``),
    ``u_plant`` (what the plant is driven with: ``u_app``, or rotor speed commands) and
    ``F_alloc`` from ``u_cmd``; all zero when the command is not ``finite``."""
    if not finite:
        for i in range(4):
            u_app[i] = 0.0
            u_plant[i] = 0.0
            F_alloc[i] = 0.0
    elif ac[AC_KIND] == ACT_ROTORS:
        if allocate_into(u_cmd, ac[AC_FMAX], int(ac[AC_DESAT]), F_alloc):
            for i in range(4):  # feasible: applied is exactly commanded
                u_app[i] = u_cmd[i]
        else:  # what the allocated forces deliver; the channels left whole as commanded
            applied_inputs_into(u_cmd, F_alloc, ac[AC_FMAX], u_app)
        if rotor_states:
            rotor_speed_commands_into(F_alloc, ac[AC_KF], u_plant)
        else:
            for i in range(4):
                u_plant[i] = u_app[i]
    else:
        saturate_into(u_cmd, umax_plant, u_app)
        for i in range(4):
            u_plant[i] = u_app[i]
