"""The compiled dispatch on a controller's kind. Generated from the registry by
``python -m quadtrack.control.dispatchgen``: do not edit (a test regenerates it and
compares)."""

from __future__ import annotations

import math

from quadtrack._jit import kernel
from quadtrack.control import adrc, backstepping, geometric, indi, pid
from quadtrack.control.spec import IO_SIZE, IO_U


@kernel(inline=True)
def uses_estimate(kind):
    """Whether controller ``kind`` flies on the ESO estimate."""
    return kind == 1 or kind == 2


@kernel(inline=True)
def uses_specific_force(kind):
    """Whether controller ``kind`` reads the accelerometer and the delivered input (``imu``)."""
    return kind == 4 or kind == 6


@kernel(inline=True)
def controller_compute(kind, y, rates, xh, ref, imu, cs, gp, cvp, umax, opts, dt, block):
    """First half of a period: the command into ``block[IO_U:IO_U+4]`` (the I/O
    block at the front of ``block``, the controller's own scratch after it)."""
    io = block[0:IO_SIZE]
    aux = block[IO_SIZE:]
    if kind == 0:  # BSC
        backstepping.controller_compute(0, y, rates, xh, ref, cs, gp, cvp, umax, opts, dt, io, aux)
    elif kind == 1:  # RA-BSC
        backstepping.controller_compute(1, y, rates, xh, ref, cs, gp, cvp, umax, opts, dt, io, aux)
    elif kind == 2:  # RAS-BSC
        backstepping.controller_compute(2, y, rates, xh, ref, cs, gp, cvp, umax, opts, dt, io, aux)
    elif kind == 3:  # SE3
        geometric.se3_compute(y, rates, ref, cs, gp, cvp, umax, dt, io, aux)
    elif kind == 4:  # PID
        pid.pid_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, io, aux)
    elif kind == 5:  # ADRC
        adrc.adrc_compute(y, ref, cs, gp, cvp, umax, io, aux)
    elif kind == 6:  # INDI
        indi.indi_compute(y, rates, ref, imu, cs, gp, cvp, umax, dt, io, aux)
    else:  # no controller has this kind
        for i in range(4):
            io[IO_U + i] = math.nan


@kernel(inline=True)
def controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, block):
    """Second half of a period: the controller's state advances with ``u_app``."""
    io = block[0:IO_SIZE]
    aux = block[IO_SIZE:]
    if kind == 0:  # BSC
        backstepping.controller_commit(0, y, u_app, cs, gp, cvp, opts, dt, io, aux)
    elif kind == 1:  # RA-BSC
        backstepping.controller_commit(1, y, u_app, cs, gp, cvp, opts, dt, io, aux)
    elif kind == 2:  # RAS-BSC
        backstepping.controller_commit(2, y, u_app, cs, gp, cvp, opts, dt, io, aux)
    elif kind == 3:  # SE3
        geometric.se3_commit(u_app, cs, gp, io, aux, dt)
    elif kind == 4:  # PID
        pid.pid_commit(u_app, cs, gp, io, aux, dt)
    elif kind == 5:  # ADRC
        adrc.adrc_commit(u_app, cs, gp, cvp, io, aux, dt)
    elif kind == 6:  # INDI
        indi.indi_commit(u_app, cs, gp, dt, aux)


@kernel(inline=True)
def diagnostics_into(kind, cs, diag, before_commit):
    """The declared diagnostics of controller ``kind`` into ``diag`` (12):
    before its commit (signals of the period's start) and after it."""
    if kind == 0:  # BSC
        backstepping.diagnostics_into(cs, diag, before_commit)
    elif kind == 1:  # RA-BSC
        backstepping.diagnostics_into(cs, diag, before_commit)
    elif kind == 2:  # RAS-BSC
        backstepping.diagnostics_into(cs, diag, before_commit)
    elif kind == 3:  # SE3
        geometric.se3_diagnostics(cs, diag, before_commit)
    elif kind == 4:  # PID
        pid.pid_diagnostics(cs, diag, before_commit)
    elif kind == 5:  # ADRC
        adrc.adrc_diagnostics(cs, diag, before_commit)
    elif kind == 6:  # INDI
        indi.indi_diagnostics(cs, diag, before_commit)
