"""quadtrack: robust quadrotor trajectory-tracking control.

Reproduces and extends Xuan-Mung & Hong (2019), "Robust Backstepping Trajectory Tracking Control
of a Quadrotor with Input Saturation via Extended State Observer" (RAS-BSC).

Conventions, stated once: SI units; world frame z-up (the paper's ``G = [0, 0, m g]``); attitude
as ZYX Euler angles ``(phi, theta, psi)`` in radians (degrees only in reports); inputs
``u1..u4`` in newtons as eq. (1) defines them.
"""

from quadtrack.analysis import run_metrics
from quadtrack.analysis.stability import check_stability
from quadtrack.attitude import euler_from_quaternion, quaternion_from_euler
from quadtrack.control import BacksteppingGains, ESOParams, PaperOptions, preset
from quadtrack.disturbance import SinusoidalDisturbance
from quadtrack.errors import InputError, NonFiniteCommand, QuadtrackError
from quadtrack.plant import plant_step
from quadtrack.reference import SinusoidalTrajectory
from quadtrack.scenario import (
    InitialState,
    MetricSettings,
    Scenario,
    SimulationSettings,
    paper_scenario,
)
from quadtrack.sim import SimResult, simulate, simulate_python
from quadtrack.sim.flight import Command, FlightController
from quadtrack.vehicle import PAPER_VEHICLE, VehicleParams

__version__ = "0.2.0"

__all__ = [
    "PAPER_VEHICLE",
    "BacksteppingGains",
    "Command",
    "ESOParams",
    "FlightController",
    "InitialState",
    "InputError",
    "MetricSettings",
    "NonFiniteCommand",
    "PaperOptions",
    "QuadtrackError",
    "Scenario",
    "SimResult",
    "SimulationSettings",
    "SinusoidalDisturbance",
    "SinusoidalTrajectory",
    "VehicleParams",
    "__version__",
    "check_stability",
    "euler_from_quaternion",
    "paper_scenario",
    "plant_step",
    "preset",
    "quaternion_from_euler",
    "run_metrics",
    "simulate",
    "simulate_python",
]
