"""Control laws as swappable objects.

A controller carries a kernel ``law(obs, z0, z1, params) -> (nu, omega, z0', z1')`` (see
``kernels`` for the layout of ``obs``: only image and angle measurements and the
reference's image sequence, never d or nu_d), its parameter array, and the initial
value of its own state z. ``command`` evaluates it once. A law written in plain Python
(not compiled with numba) runs too, through the pure-Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from visservo import kernels as K
from visservo.config import CameraConfig, ControllerConfig

SWITCH_CODES = {"sgn": K.SGN, "sat": K.SAT, "tanh": K.TANH}


class Controller(Protocol):
    law: Any
    params: np.ndarray
    z0: tuple[float, float]

    def command(self, obs: np.ndarray, z: tuple[float, float]) -> tuple[float, float, float, float]:
        """(nu, omega, z0', z1') at observation obs and controller state z."""
        ...


class KernelLaw:
    """command() for a controller whose law is a kernel law(obs, z0, z1, params)."""

    def command(self, obs: np.ndarray, z: tuple[float, float]) -> tuple[float, float, float, float]:
        return self.law(obs, z[0], z[1], self.params)


@dataclass(frozen=True)
class PaperController(KernelLaw):
    """The robust dynamic law (15) with s = sgn, sat(e1/eps) or tanh(e1/eps)."""

    k1: float
    k2: float
    Vd: float
    switch: str = "sgn"
    eps: float = 3e-3
    p0: float = 0.0

    law = staticmethod(K.paper_law)

    @property
    def params(self) -> np.ndarray:
        return np.array([self.k1, self.k2, self.Vd, SWITCH_CODES[self.switch], self.eps])

    @property
    def z0(self) -> tuple[float, float]:
        return (self.p0, 0.0)

    @classmethod
    def from_config(cls, c: ControllerConfig) -> PaperController:
        return cls(k1=c.k1, k2=c.k2, Vd=c.Vd, switch=c.switch, eps=c.eps, p0=c.p0)


def lyapunov(e1: Any, e2: Any, e3: Any, p: Any) -> Any:
    """V = (e1^2 + e2^2 + e3^2 + p^2) / 2, the paper's Lyapunov function for (16)."""
    return 0.5 * (e1 * e1 + e2 * e2 + e3 * e3 + p * p)


def lyapunov_rate(e1: Any, p: Any, d: float, k1: float, k2: float, Vd: float,
                  nu_d: Any, s: Any) -> Any:
    """dV/dt along (16) as the proof reduces it: -d k1 e1^2 - d Vd s e1 + d nu_d e1 - k2 p^2.

    With s = sgn(e1) the middle term is -d Vd |e1| as in (17).
    """
    return -d * k1 * e1 * e1 - d * Vd * s * e1 + d * nu_d * e1 - k2 * p * p


@dataclass(frozen=True)
class KanayamaController(KernelLaw):
    """Kanayama et al. (1990): needs world poses, so it back-projects the image through an
    assumed calibration (d_hat, theta0_hat); the rest of the camera is taken as known."""

    kx: float
    ky: float
    ktheta: float
    d_hat: float
    theta0_hat: float
    px: float = 0.0
    py: float = 0.0
    oc1: float = 0.0
    oc2: float = 0.0

    law = staticmethod(K.kanayama_law)
    z0 = (0.0, 0.0)

    @property
    def params(self) -> np.ndarray:
        return np.array([self.kx, self.ky, self.ktheta, self.d_hat, self.theta0_hat,
                         self.px, self.py, self.oc1, self.oc2])


@dataclass(frozen=True)
class AdaptiveController(KernelLaw):
    """Adaptive depth compensation (model.md §6); z0 = theta_hat, its estimate of 1/d."""

    k1: float
    k2: float
    gamma: float
    theta_hat0: float = 1.0

    law = staticmethod(K.adaptive_law)

    @property
    def params(self) -> np.ndarray:
        return np.array([self.k1, self.k2, self.gamma])

    @property
    def z0(self) -> tuple[float, float]:
        return (self.theta_hat0, 0.0)


def adaptive_lyapunov(e1: Any, e2: Any, e3: Any, theta_hat: Any, d: float, gamma: float) -> Any:
    """V = |e|^2 / 2 + (d / 2 gamma)(1/d - theta_hat)^2; dV/dt = -d k1 e1^2 - k2 S^2 <= 0."""
    return 0.5 * (e1 * e1 + e2 * e2 + e3 * e3) + d / (2 * gamma) * (1 / d - theta_hat) ** 2


@dataclass(frozen=True)
class PendantController(KernelLaw):
    """The operator's teach pendant (§2.2): a fixed (nu, omega), whatever is observed."""

    nu: float = 0.0
    omega: float = 0.0

    law = staticmethod(K.pendant_law)
    z0 = (0.0, 0.0)

    @property
    def params(self) -> np.ndarray:
        return np.array([self.nu, self.omega])


def controller_from_config(c: ControllerConfig, cam: CameraConfig | None = None) -> Controller:
    """The law named by c.kind; kanayama needs the camera for its assumed calibration."""
    if c.kind == "paper":
        return PaperController.from_config(c)
    if c.kind == "adaptive":
        return AdaptiveController(k1=c.k1, k2=c.k2, gamma=c.gamma, theta_hat0=c.theta_hat0)
    cam = cam or CameraConfig()
    return KanayamaController(kx=c.kx, ky=c.ky, ktheta=c.ktheta, d_hat=cam.d * c.d_hat_scale,
                              theta0_hat=cam.theta0 + c.theta0_hat_error, px=cam.px, py=cam.py,
                              oc1=cam.oc1, oc2=cam.oc2)
