"""ISS check of the DSTE observer: the plant (38)-(40) and the observer (46), simulated exactly.

The plant is written as in eq (44) with the disturbance entering the measured accelerations,
    dy/dt = F + G z + H omega,   dz/dt = A y + B dy/dt,
and the observer is the eta form (46), z_hat = eta + (B + L) y,
    d eta/dt = A y - LG (eta + (B + L) y) - L F.
With NOTES' correction of (48) (B dy/dt, not B y) the error e = z - z_hat obeys
    de/dt = -LG e - L H omega.
Inputs (F, omega) are held constant over each step, and each step is the exact matrix
exponential of the linear system (no integration error, whatever L*G is).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .observer import ObserverProblem


@dataclass(frozen=True)
class IssTrace:
    t: np.ndarray
    e: np.ndarray  # z - z_hat from the plant + observer simulation
    e_48: np.ndarray  # the same from the scalar error dynamics (48), exact for ZOH inputs
    bound_sq: np.ndarray  # eq (56): e0^2 exp(-2 k2 t) + bound57 (1 - exp(-2 k2 t))
    z: np.ndarray
    z_hat: np.ndarray


def closed_loop_matrices(problem: ObserverProblem, L) -> tuple[np.ndarray, np.ndarray]:
    """State (x1, x2, z, eta) and input (f1, f2, omega1, omega2) matrices."""
    A, B, G, H = problem.A_, problem.B_, problem.G_, problem.H_
    L = np.asarray(L, dtype=float)
    LG = float(L @ G)
    ac = np.zeros((4, 4))
    bc = np.zeros((4, 4))
    ac[0:2, 2] = G  # dy/dt = G z + F + H w
    bc[0:2, 0:2] = np.eye(2)
    bc[0:2, 2:4] = H
    ac[2, 0:2] = A  # dz/dt = A y + B dy/dt
    ac[2, 2] = float(B @ G)
    bc[2, 0:2] = B
    bc[2, 2:4] = B @ H
    ac[3, 0:2] = A - LG * (B + L)  # eta form (46)
    ac[3, 3] = -LG
    bc[3, 0:2] = -L
    return ac, bc


def _zoh(ac: np.ndarray, bc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm

    n, m = bc.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = ac * dt
    big[:n, n:] = bc * dt
    ex = expm(big)
    return ex[:n, :n], ex[:n, n:]


def simulate_error(problem: ObserverProblem, kappa_1: float, L,
                   omega: Callable[[float], np.ndarray], t_end: float, steps: int,
                   e0: float = 1.0, f: Callable[[float], np.ndarray] | None = None,
                   y0=(0.0, 0.0)) -> IssTrace:
    """Simulate plant + observer with disturbance omega(t) (held per step) from z - z_hat = e0."""
    L = np.asarray(L, dtype=float)
    LG = float(L @ problem.G_)
    a = L @ problem.H_
    ac, bc = closed_loop_matrices(problem, L)
    dt = t_end / steps
    phi, gam = _zoh(ac, bc, dt)
    y = np.asarray(y0, dtype=float)
    x = np.array([y[0], y[1], e0, -float((problem.B_ + L) @ y)])
    decay = np.exp(-LG * dt)
    t = np.linspace(0.0, t_end, steps + 1)
    e = np.empty(steps + 1)
    e48 = np.empty(steps + 1)
    z = np.empty(steps + 1)
    zh = np.empty(steps + 1)
    e48[0] = e0
    for k in range(steps + 1):
        z[k] = x[2]
        zh[k] = x[3] + float((problem.B_ + L) @ x[0:2])
        e[k] = z[k] - zh[k]
        if k == steps:
            break
        w = np.asarray(omega(t[k]), dtype=float)
        u = np.concatenate([np.zeros(2) if f is None else np.asarray(f(t[k]), float), w])
        x = phi @ x + gam @ u
        e48[k + 1] = decay * e48[k] - (1.0 - decay) / LG * float(a @ w)
    b57 = problem.omega_inf ** 2 * float(a @ a) / (4.0 * kappa_1 * problem.kappa_2)
    fade = np.exp(-2.0 * problem.kappa_2 * t)
    return IssTrace(t=t, e=e, e_48=e48, bound_sq=e0 ** 2 * fade + b57 * (1.0 - fade), z=z,
                    z_hat=zh)


def worst_constant_disturbance(problem: ObserverProblem, L) -> np.ndarray:
    """The constant omega with ||omega||_2 = omega_inf that maximises |L H omega|."""
    a = np.asarray(L, dtype=float) @ problem.H_
    return problem.omega_inf * a / np.linalg.norm(a)


@dataclass(frozen=True)
class IssSummary:
    """What the command reports: does the simulated error respect (56)/(57)?"""

    horizon: float
    max_excess: float  # max over t of e(t)^2 - bound_sq(t) (<= 0 when the bound holds)
    final_e_sq: float
    bound57: float
    model_mismatch: float  # max |e_plant - e_(48)|


def iss_summary(problem: ObserverProblem, kappa_1: float, L, steps: int = 400) -> IssSummary:
    """Worst constant disturbance from e0 = 1 over 8 time constants of kappa_2."""
    w = worst_constant_disturbance(problem, L)
    horizon = 8.0 / problem.kappa_2
    tr = simulate_error(problem, kappa_1, L, lambda _t: w, horizon, steps)
    a = np.asarray(L, dtype=float) @ problem.H_
    b57 = problem.omega_inf ** 2 * float(a @ a) / (4.0 * kappa_1 * problem.kappa_2)
    return IssSummary(horizon=horizon, max_excess=float(np.max(tr.e ** 2 - tr.bound_sq)),
                      final_e_sq=float(tr.e[-1] ** 2), bound57=b57,
                      model_mismatch=float(np.max(np.abs(tr.e - tr.e_48))))
