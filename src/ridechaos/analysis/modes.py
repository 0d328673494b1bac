"""Modal analysis: natural frequencies and mode shapes of the linear part, and the tangent modes.

Natural frequencies solve ([K] - omega^2 [M]) phi = 0, i.e. omega^2 are the
eigenvalues of [M]^-1 [K] (the paper's Sec. 3, Table 2), with [K] the linear
springs K_f2, K_r2, K_f1, K_r1 about theta = 0.

Tangent modes: eigenvalues lambda of the analytic Jacobian of the full
nonlinear model at its static equilibrium (cubic terms at their static
deflection included, dampers included).  For each oscillatory pair,
f_n = |lambda| / 2 pi, damping ratio zeta = -Re(lambda) / |lambda|,
damped frequency f_d = |Im(lambda)| / 2 pi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..models.halfcar import HalfCar, StaticEquilibrium

__all__ = ["PAPER_TABLE2_HZ", "REF10_TABLE2_HZ", "ModalResult", "modes"]

#: The paper's Table 2, "natural frequency in this research" [Hz].
PAPER_TABLE2_HZ = (1.0750, 1.8234, 9.4976, 9.8139)
#: The paper's Table 2, values of its reference [10] (Fakheari et al. 2016) [Hz].
REF10_TABLE2_HZ = (1.28, 1.80, 9.08, 9.26)
#: Coordinate names of the mode shapes.
COORDINATES = ("x_b", "theta", "x_f", "x_r")
_DOMINANT = {"x_b": "body heave", "theta": "body pitch", "x_f": "front wheel hop", "x_r": "rear wheel hop"}


@dataclass(frozen=True)
class ModalResult:
    """Modes of the half car.

    Attributes
    ----------
    natural_frequencies_hz : (4,) array, ascending
        Undamped natural frequencies of the linear part [Hz].
    mode_shapes : (4, 4) array
        Column j is mode j over (x_b [m], theta [rad], x_f [m], x_r [m]), largest |entry| = 1.
    mode_names : tuple of str
        Dominant coordinate of each mode (kinetic-energy share).
    tangent_frequencies_hz, tangent_damping_ratios, tangent_damped_frequencies_hz : (k,) arrays
        Oscillatory tangent modes at the static equilibrium, ascending.
    tangent_eigenvalues : (8,) complex array [1/s]
    static : StaticEquilibrium
        Static deflections and loads about which the tangent modes are taken.
    success : bool
    message : str
    """

    natural_frequencies_hz: np.ndarray
    mode_shapes: np.ndarray
    mode_names: tuple[str, ...]
    tangent_frequencies_hz: np.ndarray
    tangent_damping_ratios: np.ndarray
    tangent_damped_frequencies_hz: np.ndarray
    tangent_eigenvalues: np.ndarray
    static: StaticEquilibrium
    success: bool = True
    message: str = "completed"

    def text(self) -> str:
        """The tables of ``ridechaos modes``: the natural frequencies beside the paper's Table 2, the static
        deflections [mm] and the tangent modes at rest."""
        st = self.static
        lines = ["Natural frequencies of the linear part, ([K] - w^2 [M]) = 0  [Hz]",
                 f"{'mode':<18}{'ridechaos':>11}{'paper':>9}{'ref [10]':>10}"]
        lines += [f"{n:<18}{f:>11.4f}{p:>9.4f}{r:>10.2f}" for n, f, p, r in
                  zip(self.mode_names, self.natural_frequencies_hz, PAPER_TABLE2_HZ, REF10_TABLE2_HZ)]
        lines += ["", "Static equilibrium (deflections from the unloaded length, compression negative)",
                  f"  suspension  front {st.suspension_deflection_f * 1e3:9.3f} mm   rear "
                  f"{st.suspension_deflection_r * 1e3:9.3f} mm",
                  f"  tire        front {st.tire_deflection_f * 1e3:9.3f} mm   rear {st.tire_deflection_r * 1e3:9.3f} mm",
                  "", "Tangent modes at the static equilibrium (cubic terms and dampers included)",
                  f"{'f_n [Hz]':>10}{'f_d [Hz]':>10}{'zeta':>9}"]
        lines += [f"{fn:>10.4f}{fd:>10.4f}{z:>9.4f}" for fn, fd, z in
                  zip(self.tangent_frequencies_hz, self.tangent_damped_frequencies_hz, self.tangent_damping_ratios)]
        return "\n".join(lines)

    def summary(self) -> dict:
        """The JSON object of ``ridechaos modes --json``."""
        return {
            "natural_frequencies_hz": [float(x) for x in self.natural_frequencies_hz],
            "paper_table2_hz": list(PAPER_TABLE2_HZ),
            "ref10_table2_hz": list(REF10_TABLE2_HZ),
            "mode_names": list(self.mode_names),
            "mode_shapes": {name: [float(x) for x in self.mode_shapes[:, j]]
                            for j, name in enumerate(self.mode_names)},
            "tangent_frequencies_hz": [float(x) for x in self.tangent_frequencies_hz],
            "tangent_damping_ratios": [float(x) for x in self.tangent_damping_ratios],
            "tangent_damped_frequencies_hz": [float(x) for x in self.tangent_damped_frequencies_hz],
            "tangent_eigenvalues": [[float(z.real), float(z.imag)] for z in self.tangent_eigenvalues],
            "static_equilibrium": self.static.as_dict(),
            "success": self.success,
            "message": self.message,
        }

    def to_dataset(self):
        import xarray as xr

        return xr.Dataset(
            {
                "natural_frequency": ("mode", self.natural_frequencies_hz, {"units": "Hz"}),
                "paper_table2": ("mode", np.array(PAPER_TABLE2_HZ), {"units": "Hz"}),
                "ref10_table2": ("mode", np.array(REF10_TABLE2_HZ), {"units": "Hz"}),
                "mode_shape": (("coordinate", "mode"), self.mode_shapes, {"units": "1", "long_name": "normalised"}),
                "tangent_frequency": ("tangent_mode", self.tangent_frequencies_hz, {"units": "Hz"}),
                "tangent_damping_ratio": ("tangent_mode", self.tangent_damping_ratios, {"units": "1"}),
            },
            coords={"mode": list(self.mode_names), "coordinate": list(COORDINATES)},
            attrs={"success": int(self.success), "message": self.message},
        )


def modes(config: Config) -> ModalResult:
    """Natural frequencies, mode shapes and tangent modes of the half car of ``config``.

    Parameters
    ----------
    config : Config

    Returns
    -------
    ModalResult

    Notes
    -----
    The generalised symmetric problem K phi = omega^2 M phi is solved with
    ``scipy.linalg.eigh`` (M diagonal positive, K symmetric).

    References
    ----------
    The source paper, Sec. 3 and Table 2.
    """
    from scipy.linalg import eigh

    model = HalfCar.from_config(config)
    M = model.mass_matrix()
    K = model.linear_stiffness()
    from numpy.linalg import LinAlgError

    try:
        w2, phi = eigh(K, M)
    except (LinAlgError, ValueError):
        keys = ", ".join(f"vehicle.{k}" for k in ("mb", "J", "mf", "mr", "kf1", "kr1", "kf2", "kr2", "lf", "lr"))
        raise ConfigError(f"vehicle: the mass and stiffness matrices ({keys}) are too ill-conditioned for an "
                          "eigen-decomposition") from None
    freqs = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    shapes = phi / np.max(np.abs(phi), axis=0) * np.sign(phi[np.argmax(np.abs(phi), axis=0), range(4)])
    energy = np.diag(M)[:, None] * phi**2
    names = []
    for j in range(4):
        base = _DOMINANT[COORDINATES[int(np.argmax(energy[:, j]))]]
        names.append(base if base not in names else f"{base} ({j + 1})")
    lam = np.linalg.eigvals(model.jacobian_at())
    osc = lam[lam.imag > 0]
    osc = osc[np.argsort(np.abs(osc))]
    mag = np.abs(osc)
    return ModalResult(
        natural_frequencies_hz=freqs,
        mode_shapes=shapes,
        mode_names=tuple(names),
        tangent_frequencies_hz=mag / (2 * np.pi),
        tangent_damping_ratios=-osc.real / mag,
        tangent_damped_frequencies_hz=osc.imag / (2 * np.pi),
        tangent_eigenvalues=lam[np.argsort(np.abs(lam))],
        static=model.static,
    )
