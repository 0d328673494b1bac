"""Where the model stops describing a real car: the validity flags, one function for every command.

A motion over its statistics window is *valid* when none of these holds ([validity] keys):

``pitch``
    max |theta| > ``theta_max`` [rad].
``travel``
    max |suspension deflection from static| > ``suspension_travel`` [m]: beyond any real suspension's
    rattle space (without stops the paper's model lets it grow without bound; with stops it is bounded by
    the stops, and ``bottoming`` is the test that matters).
``bottoming``
    with ``stops.enabled``: a stop force above ``bottoming_load_factor`` x the static load of its suspension
    (|F_s| = m_b g l_r / L front, m_b g l_f / L rear).  The default 3 is the road dynamic load factor of
    vehicle structures (Crolla (ed.), *Automotive Engineering*, 2009, sec. 4.3.2: static loads "often
    multiplied by factors of 2 or 3"; Brown, Robertson & Serpento, *Motor Vehicle Structures*, 2002:
    2.5-3 on the road, 4 off road): the car is then bottoming, an abuse load case, not ride.
``lift-off``
    a unilateral tire off the road (contact force <= 0) for more than ``liftoff_fraction`` of the window:
    the wheel no longer holds the road.
``tire-tension``
    a bilateral tire in tension at any time (the wheel would leave the road; the law is not valid there).
``tire-load``
    a tire load above ``tire_load_factor`` x its static load (m_w g + |F_s|), the same load factor.
``roll``
    the full car (:mod:`ridechaos.models.fullcar`): max |phi| > ``theta_max``, the pitch's limit on body
    angles.  Passenger cars roll 3-7 degrees per g of lateral acceleration (Gillespie, *Fundamentals of
    Vehicle Dynamics*, 1992, ch. 8), so 0.35 rad (20 degrees) is far past anything a car on its wheels
    reaches; beyond it the body would be on its stops or tipping.

Every command that labels a motion (``simulate``, ``sweep``, ``classify``, ``map``, the report) calls
:func:`check` with the window's max |.| per channel and the tires' lift-off fractions, and writes the flag
names beside its result.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from .config import Config

__all__ = ["FLAG_NAMES", "Flag", "Limits", "check", "flag_bits", "bits_names"]

#: The flags, in the order of their bits in :func:`flag_bits` (bit i = 2**i).
FLAG_NAMES = ("pitch", "travel", "bottoming", "lift-off", "tire-tension", "tire-load", "roll")
_AXLES = (("front", "f"), ("rear", "r"))


@dataclass(frozen=True)
class Flag:
    """One reason a motion is not valid: ``name`` (one of :data:`FLAG_NAMES`) and a one-line ``message``
    with the value and the limit."""

    name: str
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class Limits:
    """The limits of :func:`check` for one configuration, with the static loads they scale [N]."""

    theta_max: float
    travel: float
    stops: bool
    stop_load: tuple[float, float]
    stop_factor: float
    liftoff: float
    bilateral: bool
    tire_load: tuple[float, float]
    tire_factor: float

    @classmethod
    def from_config(cls, config: Config) -> "Limits":
        from .models.halfcar import static_equilibrium

        v = config.validity
        st = static_equilibrium(config)
        return cls(theta_max=v.theta_max, travel=v.suspension_travel, stops=bool(config.stops.enabled),
                   stop_load=(abs(st.suspension_force_f), abs(st.suspension_force_r)),
                   stop_factor=v.bottoming_load_factor, liftoff=v.liftoff_fraction,
                   bilateral=config.nonlinear.tire_contact == "bilateral",
                   tire_load=(st.tire_force_f, st.tire_force_r), tire_factor=v.tire_load_factor)


def check(limits: Limits | Config, max_abs: Mapping[str, float], liftoff: Mapping[str, float]) -> list[Flag]:
    """The flags of a motion (empty: valid).

    Parameters
    ----------
    limits : Limits or Config
    max_abs : mapping channel name -> max |.| over the window, in SI units: ``theta``, ``phi`` (the full car),
        ``suspension_deflection_f/_r``, ``tire_force_f/_r``, ``jounce_stop_force_f/_r``,
        ``rebound_stop_force_f/_r``; a channel that is absent or NaN is not checked.
    liftoff : mapping ``front``/``rear`` -> fraction of the window with tire force <= 0 (bilateral: < 0).
    """
    if isinstance(limits, Config):
        limits = Limits.from_config(limits)
    L = limits
    out: list[Flag] = []

    def get(name):
        x = max_abs.get(name, math.nan)
        return float(x) if x is not None else math.nan

    th = get("theta")
    if th > L.theta_max:
        out.append(Flag("pitch", f"max |theta| = {th:.4g} rad > validity.theta_max = {L.theta_max:g}"))
    ph = get("phi")
    if ph > L.theta_max:
        out.append(Flag("roll", f"max |phi| = {ph:.4g} rad > validity.theta_max = {L.theta_max:g} (the body "
                                "angles' limit)"))
    for side, s in _AXLES:
        d = get(f"suspension_deflection_{s}")
        if d > L.travel:
            out.append(Flag("travel", f"{side} max |suspension deflection| = {d:.4g} m > "
                                      f"validity.suspension_travel = {L.travel:g}"))
    if L.stops:
        for k, (side, s) in enumerate(_AXLES):
            lim = L.stop_factor * L.stop_load[k]
            for stop in ("jounce", "rebound"):
                f = get(f"{stop}_stop_force_{s}")
                if f > lim:
                    out.append(Flag("bottoming", f"{side} {stop} stop force {f:.4g} N > validity.bottoming_load_factor"
                                                 f" = {L.stop_factor:g} x static suspension load {L.stop_load[k]:.4g} N"))
    for k, (side, s) in enumerate(_AXLES):
        lift = float(liftoff.get(side, math.nan))
        if L.bilateral:
            if lift > 0:
                out.append(Flag("tire-tension", f"{side} bilateral tire in tension {lift:.1%} of the time (the wheel "
                                                "would leave the road)"))
        elif lift > L.liftoff:
            out.append(Flag("lift-off", f"{side} wheel off the road {lift:.1%} of the time > "
                                        f"validity.liftoff_fraction = {L.liftoff:g}"))
        n = get(f"tire_force_{s}")
        lim = L.tire_factor * L.tire_load[k]
        if n > lim:
            out.append(Flag("tire-load", f"{side} tire load {n:.4g} N > validity.tire_load_factor = "
                                         f"{L.tire_factor:g} x static {L.tire_load[k]:.4g} N"))
    return out


def flag_bits(flags) -> int:
    """The flags as bits (bit i for :data:`FLAG_NAMES` [i]); 0 when valid."""
    b = 0
    for f in flags:
        b |= 1 << FLAG_NAMES.index(f.name if isinstance(f, Flag) else f)
    return b


def bits_names(bits: int) -> list[str]:
    """Inverse of :func:`flag_bits`: the flag names set in ``bits``."""
    return [n for i, n in enumerate(FLAG_NAMES) if int(bits) >> i & 1]


def names(flags) -> list[str]:
    """The distinct flag names, in :data:`FLAG_NAMES` order."""
    got = {f.name for f in flags}
    return [n for n in FLAG_NAMES if n in got]
