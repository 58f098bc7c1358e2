"""The paper's ambiguities and misprints, as named options, and the two presets.

Each field of :class:`PaperOptions` is one place where the paper (Xuan-Mung & Hong, 2019) is
ambiguous, inconsistent or misprinted, plus two extensions (start-up, feed-forward). Presets:

``flight`` (the defaults of :class:`PaperOptions`)
    The law as well as the paper's equations allow: ``matched``'s readings, with the observer
    and the filters started at the first measurement (no start-up peaking).
``matched`` (``quadtrack reproduce``)
    The readings that best reproduce Tables 3-4 among those that keep every term the paper
    prints and the paper's stated properties, with the paper's start-up (observer and filters
    from zero, as its Figures show). Measured by ``quadtrack.study.options_study``; see
    ``docs/options.md``.
``literal``
    Every choice as printed, wherever the printed form can run.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from quadtrack import _validate as v
from quadtrack.errors import InputError

__all__ = ["OPTION_CHOICES", "PRESETS", "PaperOptions", "preset"]

#: Allowed values of every option; the first entry is the literal reading (except ``eso_input``:
#: the paper's U_hat uses the computed u, but both presets feed the ESO the applied input, as the
#: observer must see what the actuators delivered; ``"commanded"`` is kept for studies).
OPTION_CHOICES: dict[str, tuple[str, ...]] = {
    "b1": ("printed", "standard"),
    "algebraic_loop": ("solve", "delay", "exclude"),
    "delta_f": ("realized", "thrust"),
    "delta_u2_units": ("input", "rate"),
    "attitude_rate": ("filter", "difference", "zero", "reference"),
    "eso_init": ("zero", "measured"),
    "filter_init": ("zero", "measured"),
    "d2": ("torque", "angular_acceleration"),
    "theta_d": ("arctan", "atan2"),
    "u_max_units": ("input", "moment"),
    "eso_input": ("applied", "commanded"),
    "eso_integration": ("euler", "rk4"),
    "feedforward": ("filter", "reference"),
}

# Index of each option in the packed int array read by the compiled kernels. The plant's and the
# observer's flags are declared by those components (they never import control).
from quadtrack.observer.eso import (  # noqa: E402
    O_ESO_APPLIED,
    O_ESO_INIT_MEASURED,
    O_ESO_RK4,
    OBSERVER_FLAGS,
)
from quadtrack.plant.options import O_B1_PRINTED, O_D2_ACCEL, PLANT_FLAGS  # noqa: E402

O_LOOP = 1  # 0 solve, 1 delay, 2 exclude
O_DF_THRUST = 2
O_DU2_RATE = 3
O_ATT_RATE = 4  # 0 filter, 1 difference, 2 zero, 3 reference
O_FILTER_INIT_MEASURED = 6
O_ATAN2 = 8
O_UMAX_MOMENT = 9
O_FF_REFERENCE = 12
O_SIZE = 13
_CONTROL_FLAGS = (O_LOOP, O_DF_THRUST, O_DU2_RATE, O_ATT_RATE, O_FILTER_INIT_MEASURED, O_ATAN2,
                  O_UMAX_MOMENT, O_FF_REFERENCE)
assert sorted(PLANT_FLAGS + OBSERVER_FLAGS + _CONTROL_FLAGS) == list(range(O_SIZE))

LOOP_SOLVE = 0
LOOP_DELAY = 1
LOOP_EXCLUDE = 2

ATT_RATE_FILTER = 0
ATT_RATE_DIFFERENCE = 1
ATT_RATE_ZERO = 2
ATT_RATE_REFERENCE = 3


@dataclass(frozen=True, kw_only=True)
class PaperOptions:
    """How quadtrack reads each ambiguous or misprinted part of the paper.

    The defaults are the ``flight`` preset.

    Parameters
    ----------
    b1 : {"printed", "standard"}
        Second component of ``B1`` in eqs. (2) and (34). Printed:
        ``s(phi)s(theta)c(psi) - c(phi)s(psi)``, which is not a unit vector; standard (ZYX Euler
        angles): ``c(phi)s(theta)s(psi) - s(phi)c(psi)``, the one eq. (35) inverts.
    algebraic_loop : {"solve", "delay", "exclude"}
        ``F`` in (33) contains ``zeta1_dot = -k3 zeta1 + dF`` and ``dF = sat(F) - F`` depends on
        ``F`` (likewise ``U2`` and ``zeta2_dot`` in (46)). ``solve``: the implicit equation is
        solved exactly (it has a unique closed-form root); ``delay``: ``dF`` and ``dU2`` of the
        previous control period are used; ``exclude``: ``F`` (``U2``) is computed with
        ``zeta1_dot`` (``zeta2_dot``) replaced by ``-k3 zeta1`` (``-k6 zeta2``), the saturation
        then supplies ``dF = sat(F) - F`` and ``zeta1_dot = -k3 zeta1 + dF``. ``exclude`` is the
        only reading under which the closed-loop error equations (48)-(51) hold exactly
        (``solve`` leaves an extra ``dF`` in (48) and halves what drives ``zeta1``).
    delta_f : {"realized", "thrust"}
        What ``sat(F)`` means when only the thrust ``u1`` saturates. ``realized``:
        ``sat(F) = (B1(X4) sat(u1) - G)/m`` with the measured attitude, as the note after (33)
        reads; ``thrust``: the commanded thrust vector scaled to the available thrust,
        ``dF = (sat(u1) - u1)/m * b`` with ``b`` the commanded thrust direction.
    delta_u2_units : {"input", "rate"}
        In (46) ``zeta2_dot = -k6 zeta2 + dU2`` adds an input (N) to a rate error (rad/s); (50)
        needs ``B5 dU2``. ``input``: as printed; ``rate``: ``zeta2_dot = -k6 zeta2 + B5 dU2``.
    attitude_rate : {"filter", "difference", "zero", "reference"}
        How the derivative of the desired attitude in (38) is obtained: a first-order filter like
        (26)/(40) with constant ``tau4``; a backward difference over one period; zero; or, an
        extension of the paper, along the reference: (35) differentiated with ``F' = P_d'''``
        (the reference's jerk; the feedback part of ``F`` held) and ``psi_d'`` the reference's
        heading rate, a feed-forward that differentiates no measurement.
    eso_init : {"zero", "measured"}
        ESO initial state: all zero, or position and attitude estimates set to the first
        measurement (the rest zero).
    filter_init : {"zero", "measured"}
        Initial states of the filters (26), (40) and of the attitude-rate filter: zero, or the
        first value of their input (so the first derivative estimate is zero).
    d2 : {"torque", "angular_acceleration"}
        Whether ``d2`` of (60) is a moment [N m] as (2) reads (``X6 = J^-1 d2``) or an angular
        acceleration [rad/s^2] (``X6 = d2``).
    theta_d : {"arctan", "atan2"}
        ``theta_d`` in (35) with ``arctan`` as printed or the four-quadrant ``atan2``.
    u_max_units : {"input", "moment"}
        Whether ``u_max`` of Table 1 bounds ``u_i`` as (3)-(4) say (``u2..u4`` are forces by
        (1)), or, as Table 1's unit N m says, the moments ``l u2, l u3, c_d u4``.
    eso_input : {"applied", "commanded"}
        The input in ``U_hat`` of (8): the applied ``sat(u)`` (both presets), or the computed
        ``u`` the paper's symbols show (then the ESO reads the saturation deficit as a
        disturbance).
    eso_integration : {"euler", "rk4"}
        Discretisation of the continuous ESO (8) over one control period (input held).
    feedforward : {"filter", "reference"}
        Where the derivatives of the virtual velocity (25) and of the desired heading come from.
        ``filter``: the paper's dynamic-surface filter (26) and the attitude-rate reading above;
        ``reference``: analytically, ``X2_bar' = -k1 (X2_hat - P_d') + P_d''`` and
        ``psi_d' `` from the reference's acceleration and heading rate (roll and pitch still
        follow ``attitude_rate``; (40) keeps its filter). An extension of the paper.
    """

    b1: str = "standard"
    algebraic_loop: str = "exclude"
    delta_f: str = "thrust"
    delta_u2_units: str = "rate"
    attitude_rate: str = "filter"
    eso_init: str = "measured"
    filter_init: str = "measured"
    d2: str = "angular_acceleration"
    theta_d: str = "atan2"
    u_max_units: str = "input"
    eso_input: str = "applied"
    eso_integration: str = "rk4"
    feedforward: str = "filter"

    def __post_init__(self) -> None:
        for f in fields(self):
            v.choice(f.name, getattr(self, f.name), OPTION_CHOICES[f.name])

    def replace(self, **changes: str) -> PaperOptions:
        """Copy with some options changed."""
        return replace(self, **changes)

    def pack(self) -> np.ndarray:
        """Flat int64 array read by the compiled kernels (layout ``O_*``)."""
        a = np.zeros(O_SIZE, dtype=np.int64)
        a[O_B1_PRINTED] = self.b1 == "printed"
        a[O_LOOP] = OPTION_CHOICES["algebraic_loop"].index(self.algebraic_loop)
        a[O_DF_THRUST] = self.delta_f == "thrust"
        a[O_DU2_RATE] = self.delta_u2_units == "rate"
        a[O_ATT_RATE] = OPTION_CHOICES["attitude_rate"].index(self.attitude_rate)
        a[O_ESO_INIT_MEASURED] = self.eso_init == "measured"
        a[O_FILTER_INIT_MEASURED] = self.filter_init == "measured"
        a[O_D2_ACCEL] = self.d2 == "angular_acceleration"
        a[O_ATAN2] = self.theta_d == "atan2"
        a[O_UMAX_MOMENT] = self.u_max_units == "moment"
        a[O_ESO_APPLIED] = self.eso_input == "applied"
        a[O_ESO_RK4] = self.eso_integration == "rk4"
        a[O_FF_REFERENCE] = self.feedforward == "reference"
        return a

    def differences(self, other: PaperOptions) -> dict[str, tuple[str, str]]:
        """Options whose values differ: ``{name: (self value, other value)}``."""
        return {f.name: (getattr(self, f.name), getattr(other, f.name))
                for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)}


#: The named presets.
PRESETS: dict[str, PaperOptions] = {
    "flight": PaperOptions(),
    "matched": PaperOptions(eso_init="zero", filter_init="zero"),
    "literal": PaperOptions(**{name: choices[0] for name, choices in OPTION_CHOICES.items()}),
}


def preset(name: str) -> PaperOptions:
    """The options of a named preset.

    Parameters
    ----------
    name : {"flight", "matched", "literal"}
    """
    if name not in PRESETS:
        raise InputError("preset", name, "must be one of " + ", ".join(repr(p) for p in PRESETS))
    return PRESETS[name]
