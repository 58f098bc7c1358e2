"""Scenarios as validated data: the paper's Section 6 study and its variations.

A :class:`Scenario` holds everything a run needs (vehicle, controller model, gains, ESO, options,
disturbance, trajectory, initial state, time settings, metric settings) as frozen, validated
dataclasses. It is built from plain mappings (TOML tables, ``--set`` overrides); unknown keys are
rejected by name and every bad value raises :class:`~quadtrack.errors.InputError` naming its path.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from quadtrack import _validate as v
from quadtrack._config import build, set_path, to_dict
from quadtrack.control.gains import BacksteppingGains, ControlSettings, ESOParams
from quadtrack.control.options import PaperOptions, preset
from quadtrack.control.registry import CONTROLLER_NAMES, ControllerGains
from quadtrack.disturbance.sinusoid import SinusoidalDisturbance
from quadtrack.disturbance.wind import WindSettings
from quadtrack.errors import InputError
from quadtrack.estimation.ekf import EstimationSettings
from quadtrack.reference.library import trajectory_from_dict, trajectory_to_dict
from quadtrack.reference.min_snap import MinSnapTrajectory
from quadtrack.reference.trajectory import SinusoidalTrajectory
from quadtrack.scenario.realism import (
    ActuationSettings,
    MismatchSettings,
    PlantSettings,
)
from quadtrack.sensors.model import SensorSettings
from quadtrack.vehicle.params import VehicleParams

__all__ = ["InitialState", "MetricSettings", "Scenario", "SimulationSettings", "paper_scenario"]


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """Initial plant state (Table 2).

    Parameters
    ----------
    position : tuple of 3 floats
        ``P0`` [m].
    velocity : tuple of 3 floats
        ``P0'`` [m/s].
    attitude : tuple of 3 floats
        ``Theta0 = (phi, theta, psi)`` [rad]; Table 2 gives ``[0, 0, 6] deg``.
    angular_rate : tuple of 3 floats
        ``Theta0'`` [rad/s].
    """

    position: tuple[float, float, float] = (-5.0, 3.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude: tuple[float, float, float] = (0.0, 0.0, math.radians(6.0))
    angular_rate: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "attitude", "angular_rate"):
            object.__setattr__(self, name, v.vector(name, getattr(self, name), 3))

    def state(self) -> list[float]:
        """The 12-entry state ``[P, P', Theta, Theta']`` of the paper's plant."""
        return [*self.position, *self.velocity, *self.attitude, *self.angular_rate]

    def rigid_body_state(self) -> list[float]:
        """The 17-entry rigid-body state ``[P, P', q, omega, Omega]`` (rotors still)."""
        from quadtrack.plant.rigid_body import quaternion_wxyz_from_euler

        f, t, _ = self.attitude
        q = quaternion_wxyz_from_euler(*self.attitude)
        df, dt_, dp = self.angular_rate
        # body rates from Euler rates: omega = W(Theta)^-1 Theta'
        w = [df - math.sin(t) * dp,
             math.cos(f) * dt_ + math.sin(f) * math.cos(t) * dp,
             -math.sin(f) * dt_ + math.cos(f) * math.cos(t) * dp]
        return [*self.position, *self.velocity, *q, *w, 0.0, 0.0, 0.0, 0.0]


@dataclass(frozen=True, kw_only=True)
class SimulationSettings:
    """Time settings of the engine.

    Parameters
    ----------
    duration : float
        Simulated time [s] (150 in the paper).
    dt : float
        Control period [s] (0.0025 s, 400 Hz, in the paper); inputs are held over it.
    substeps : int
        Classical RK4 steps of the plant per control period.
    record_every : int
        Record one row every this many control periods.
    max_position, max_speed, max_rate : float
        A run whose ``|P|`` [m], ``|P'|`` [m/s] or ``|Theta'|`` [rad/s] exceeds these stops as
        diverged.
    """

    duration: float = 150.0
    dt: float = 0.0025
    substeps: int = 4
    record_every: int = 1
    max_position: float = 1.0e4
    max_speed: float = 1.0e3
    max_rate: float = 1.0e3

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration", v.positive("duration", self.duration))
        object.__setattr__(self, "dt", v.positive("dt", self.dt))
        object.__setattr__(self, "substeps", v.positive_int("substeps", self.substeps, 1000))
        object.__setattr__(self, "record_every", v.positive_int("record_every", self.record_every,
                                                                10**9))
        for name in ("max_position", "max_speed", "max_rate"):
            object.__setattr__(self, name, v.positive(name, getattr(self, name)))
        if self.dt > self.duration:
            raise InputError("dt", self.dt, f"must not exceed duration ({self.duration})")
        if self.duration / self.dt > 1e12:  # (a run's memory is checked later, by its size)
            raise InputError("dt", self.dt, f"gives {self.duration / self.dt:.3g} control "
                             f"periods over duration = {self.duration:g} s (at most 1e12)")

    @property
    def n_steps(self) -> int:
        """Number of control periods."""
        return round(self.duration / self.dt)


@dataclass(frozen=True, kw_only=True)
class MetricSettings:
    """Definitions behind the metrics of Tables 3 and 4.

    Parameters
    ----------
    stage1 : tuple of 2 floats
        Window [s] of the first flight stage (no disturbance); convergence times are measured in
        it.
    stage2 : tuple of 2 floats
        Window [s] of the second stage (disturbance on); peak-to-peak errors are measured in it.
    convergence : {"settling", "band"}
        Definition of the convergence time. ``settling`` (default): the settling time, the first
        time after which an error stays within ``settling_fraction`` of its initial value until
        the end of stage 1 (an axis whose error grows past twice its initial value, such as one
        that starts on the reference, uses its stage-1 peak instead; see
        :func:`~quadtrack.analysis.metrics.settling_time`). ``band``: fixed bands.
    settling_fraction : float
        Relative band of ``settling`` (0.02: the 2 % settling time).
    position_band : float
        Fixed band [m] of ``band``: a position error has converged at the first time after
        which it stays within ``+-position_band`` until the end of stage 1.
    heading_band_deg : float
        Fixed band of the heading error [deg] of ``band``.
    lost_track_m : float
        A run that completes with a stage-2 error along an axis larger than this [m] has status
        ``lost_track``, not ``ok``: it flew, it did not track (3 m, the bench's rule).
    """

    stage1: tuple[float, float] = (0.0, 50.0)
    stage2: tuple[float, float] = (50.0, 150.0)
    convergence: str = "settling"
    settling_fraction: float = 0.02
    position_band: float = 0.05
    heading_band_deg: float = 0.1
    lost_track_m: float = 3.0

    def __post_init__(self) -> None:
        for name in ("stage1", "stage2"):
            w = v.vector(name, getattr(self, name), 2, v.nonnegative)
            if w[1] <= w[0]:
                raise InputError(name, list(w), "end must be after start")
            object.__setattr__(self, name, w)
        v.choice("convergence", self.convergence, ("settling", "band"))
        f = v.positive("settling_fraction", self.settling_fraction)
        if not f < 1:
            raise InputError("settling_fraction", f, "must be below 1")
        object.__setattr__(self, "settling_fraction", f)
        object.__setattr__(self, "position_band", v.positive("position_band", self.position_band))
        object.__setattr__(self, "heading_band_deg",
                           v.positive("heading_band_deg", self.heading_band_deg))
        object.__setattr__(self, "lost_track_m", v.positive("lost_track_m", self.lost_track_m))

    def describe(self) -> str:
        """The convergence criterion in words, for table captions."""
        if self.convergence == "settling":
            return f"{100 * self.settling_fraction:g} % settling time"
        return f"band +-{self.position_band:g} m, +-{self.heading_band_deg:g} deg"


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """Everything one study needs; the default is the paper's Section 6.

    Parameters
    ----------
    name : str
        A label for reports.
    vehicle : VehicleParams
        The nominal vehicle (Table 1): what the ESO and the controller know.
    mismatch : MismatchSettings
        Factors that turn the nominal vehicle into the true plant.
    plant : PlantSettings
        Paper model or rigid body, and what it includes.
    actuation : ActuationSettings
        Per-channel saturation or rotor-level allocation with motor dynamics.
    sensors : SensorSettings
        Perfect measurement (the paper) or GPS / barometer / INS models.
    estimation : EstimationSettings
        What each controller flies on: the navigation filter or the raw measurements (each
        controller's source's choice by default).
    wind : WindSettings
    gains : BacksteppingGains
        Gains of the paper's law: what RAS-BSC, RA-BSC and BSC fly unless their own
        ``[controller_gains.NAME]`` table is given (the paper's table, kept as their alias).
    controller_gains : ControllerGains
        Every controller's gains, one table each (``[controller_gains.SE3]``,
        ``[controller_gains.RAS-BSC]``).
    eso : ESOParams
    options : PaperOptions
        Readings of the paper's ambiguities (a preset name is accepted when built from data).
    control : ControlSettings
        Extensions of the paper's law (tilt limit, position feedback).
    disturbance : SinusoidalDisturbance
    trajectory : SinusoidalTrajectory or MinSnapTrajectory
    initial : InitialState
    simulation : SimulationSettings
    metrics : MetricSettings
    controllers : tuple of str
        Which controllers a study flies.
    """

    name: str = "paper"
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    mismatch: MismatchSettings = field(default_factory=MismatchSettings)
    plant: PlantSettings = field(default_factory=PlantSettings)
    actuation: ActuationSettings = field(default_factory=ActuationSettings)
    sensors: SensorSettings = field(default_factory=SensorSettings)
    estimation: EstimationSettings = field(default_factory=EstimationSettings)
    wind: WindSettings = field(default_factory=WindSettings)
    gains: BacksteppingGains = field(default_factory=BacksteppingGains)
    controller_gains: ControllerGains = field(default_factory=ControllerGains)
    eso: ESOParams = field(default_factory=ESOParams)
    options: PaperOptions = field(default_factory=PaperOptions)
    control: ControlSettings = field(default_factory=ControlSettings)
    disturbance: SinusoidalDisturbance = field(default_factory=SinusoidalDisturbance)
    trajectory: SinusoidalTrajectory | MinSnapTrajectory = field(
        default_factory=SinusoidalTrajectory)
    initial: InitialState = field(default_factory=InitialState)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    metrics: MetricSettings = field(default_factory=MetricSettings)
    controllers: tuple[str, ...] = ("RAS-BSC", "RA-BSC", "BSC")

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise InputError("name", self.name, "must be a string")
        sections = {"vehicle": VehicleParams, "mismatch": MismatchSettings,
                    "plant": PlantSettings, "actuation": ActuationSettings,
                    "sensors": SensorSettings, "estimation": EstimationSettings,
                    "wind": WindSettings,
                    "gains": BacksteppingGains, "controller_gains": ControllerGains,
                    "eso": ESOParams, "options": PaperOptions,
                    "control": ControlSettings, "disturbance": SinusoidalDisturbance,
                    "initial": InitialState, "simulation": SimulationSettings,
                    "metrics": MetricSettings}
        for name, cls in sections.items():
            if not isinstance(getattr(self, name), cls):
                raise InputError(name, getattr(self, name), f"must be a {cls.__name__} table")
        if not isinstance(self.trajectory, SinusoidalTrajectory | MinSnapTrajectory):
            raise InputError("trajectory", self.trajectory, "must be a trajectory table")
        if self.actuation.model == "rotors" and self.plant.model != "rigid_body":
            raise InputError("actuation.model", "rotors",
                             "rotor-level actuation needs plant.model = 'rigid_body'")
        weight = self.plant_vehicle.mass * self.plant_vehicle.gravity
        if self.actuation.model == "rotors":
            thrust = 4 * self.actuation.f_max
            if thrust <= weight:
                raise InputError("actuation.f_max", self.actuation.f_max,
                                 f"4 x f_max = {thrust:g} N cannot hold the weight m g = "
                                 f"{weight:g} N")
        elif self.vehicle.u_max[0] <= weight:
            raise InputError("vehicle.u_max[0]", self.vehicle.u_max[0],
                             f"cannot hold the weight m g = {weight:g} N")
        ctrl = self.controllers
        if isinstance(ctrl, str):
            ctrl = (ctrl,)
        ctrl = tuple(ctrl)
        if not ctrl:
            raise InputError("controllers", list(ctrl), "must name at least one controller")
        for c in ctrl:
            v.choice("controllers", c, CONTROLLER_NAMES)
        object.__setattr__(self, "controllers", ctrl)
        for c in self.estimation.controllers:
            v.choice("estimation.controllers", c, CONTROLLER_NAMES)

    @property
    def model(self) -> VehicleParams:
        """The vehicle model the controller and the ESO use (the nominal vehicle)."""
        return self.vehicle

    @property
    def plant_vehicle(self) -> VehicleParams:
        """The true plant's parameters (nominal vehicle with the mismatch applied)."""
        return self.mismatch.apply(self.vehicle)

    def replace(self, **changes: Any) -> Scenario:
        """Copy with some sections replaced."""
        return replace(self, **changes)

    def inert_fields(self) -> list[str]:
        """One line per field set to something the selected plant does not feel (the CLI prints
        them as notes): wind on the paper plant moves it only through eq. (2)'s small linear
        damping, and the rigid body's drag and rotor terms do not exist there."""
        out = []
        if self.plant.model == "paper":
            if not self.wind.calm:
                k = max(self.vehicle.translational_damping)
                out.append(f"wind acts on the paper plant (plant.model = \"paper\") only through "
                           f"eq. (2)'s damping vehicle.translational_damping <= {k:g} N s/m, "
                           f"{100 * k / (self.vehicle.mass * self.vehicle.gravity):.2g} % of "
                           "the weight per m/s: set plant.model = \"rigid_body\" (or fly "
                           "f450-realistic) for its drag")
            if any(self.plant.quadratic_drag):
                out.append("plant.quadratic_drag acts on the rigid body only (plant.model = "
                           "\"rigid_body\"); the paper plant ignores it")
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (JSON/TOML friendly); ``from_dict`` of it gives this scenario."""
        d = to_dict(self)
        d["trajectory"] = trajectory_to_dict(self.trajectory)
        return _without_nones(d)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> Scenario:
        """Build and validate a scenario from plain data.

        ``data["options"]`` may hold ``preset = "flight" | "matched" | "literal"`` (default
        ``flight``) and individual options that override the preset's. Errors name the dotted
        path and, if given, the ``source``.
        """
        try:
            data = dict(data)
            options = data.pop("options", None)
            if options is not None:
                if not isinstance(options, Mapping):
                    raise InputError("options", options, "must be a table")
                options = dict(options)
                try:
                    base = preset(options.pop("preset", "flight"))
                except InputError as err:
                    raise err.within("options") from None
                known = PaperOptions.__dataclass_fields__
                for key, value in options.items():
                    if key not in known:
                        raise InputError(f"options.{key}", value, "unknown option; expected "
                                         "one of preset, " + ", ".join(known))
                try:
                    opts = base.replace(**options)
                except InputError as err:
                    raise err.within("options") from None
                data["options"] = opts
            if "trajectory" in data and isinstance(data["trajectory"], Mapping):
                data["trajectory"] = trajectory_from_dict(data["trajectory"])
            return build(cls, data)
        except InputError as err:
            raise (err.from_source(source) if source else err) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a scenario file (TOML)."""
        from quadtrack._toml import read_toml

        path = Path(path)
        return cls.from_dict(read_toml(path, "scenario"), source=str(path))

    def with_overrides(self, overrides: Mapping[str, Any], source: str = "--set") -> Scenario:
        """Copy with dotted-path overrides applied, e.g. ``{"vehicle.mass": 2.2}``."""
        data = self.to_dict()
        data["options"] = {} if "options.preset" in overrides else to_dict(self.options)
        for key, value in overrides.items():
            set_path(data, key, value)
        return Scenario.from_dict(data, source=source)


def _without_nones(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _without_nones(v) for k, v in d.items() if v is not None}
    if isinstance(d, list):
        return [_without_nones(v) for v in d]
    if isinstance(d, float) and math.isinf(d):
        return 1e300 if d > 0 else -1e300
    return d


def parse_override(text: str) -> tuple[str, Any]:
    """Parse an override ``KEY=VALUE``; VALUE is a TOML value (a bare word is a string).

    Nothing is evaluated as code.

    Parameters
    ----------
    text : str
        E.g. ``"vehicle.mass=2.2"`` or ``"gains.k1=[1, 1, 0.3]"``.
    """
    if "=" not in text:
        raise InputError("--set", text, "must look like key=value, e.g. vehicle.mass=2.2")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part.replace("-", "_").isidentifier() for part in key.split(".")):
        raise InputError("--set", text, "the key must be a dotted name, e.g. eso.omega1")
    raw = raw.strip()
    from quadtrack._toml import MAX_BYTES, MAX_DEPTH, _depths

    if len(raw) > MAX_BYTES or max(_depths(f"v = {raw}")) > MAX_DEPTH:
        raise InputError("--set", key, f"its value is longer than {MAX_BYTES} characters or "
                         f"nests deeper than {MAX_DEPTH} levels")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def paper_scenario(preset_name: str = "matched") -> Scenario:
    """The paper's Section 6 study under an options preset.

    Parameters
    ----------
    preset_name : {"matched", "literal"}
    """
    return Scenario(options=preset(preset_name))
