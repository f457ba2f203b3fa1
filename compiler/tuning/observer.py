"""The DSTE observer-gain problem of seed eq (44)-(60): parameters, matrices, LMIs, fitness, box.

Conventions (see docs/observer.md):
- states y = (x1, x2) = (ring speed, speed of point B referred to the ring side), z = x3 =
  T_TI / T_TI_nom (dimensionless); L is a 1x2 row, G a 2x1 column, H a 2x2 matrix, so L*G is a
  scalar (1/s) and L*H = (a1, a2) a row.
- (51) and the first LMI of (58) are the same scalar inequality L*G - kappa_1 - kappa_2 >= 0;
  the second LMI is the 3x3 block [[L*G - kappa_1 - kappa_2, L*H], [(L*H)^T, I]] >= 0.
- bound (57) is a bound on e(inf)^2; e_lim (59) a bound on |e(inf)| for unit steps in both
  disturbance channels; the fitness (60) is |bound(57) - e_lim(59)| as printed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from pshev_dsl.diagnostics import UsageError

# The paper's statement "0.0166 * T_TI_nom * i0 = 33.57 N.m" (section V.B) fixes T_TI_nom.
PAPER_TORQUE_ERROR = 33.57
PAPER_ERROR_FACTOR = 0.0166

# name -> (default, unit, reason); None means "derived from other parameters".
PARAMETERS: dict[str, tuple[float | None, str, str]] = {
    "i0": (4.044, "1", "final drive ratio, Table 1"),
    "m_vehicle": (1538.0, "kg", "vehicle mass, Table 1"),
    "r_wheel": (0.31, "m", "wheel radius, Table 1"),
    "J_ring": (0.0017, "kg.m2", "ring inertia, Table 1"),
    "k_TI": (2864.0, "N.m/rad", "equivalent TI torsional stiffness, Table 1"),
    "C_TI": (15.0, "N.m.s/rad", "equivalent TI torsional damping, Table 1"),
    "T_TI_nom": (None, "N.m", "nominal TI torque: 33.57 / (0.0166 * i0), section V.B"),
    "I_R": (None, "kg.m2", "ring-side inertia of eq (34): the ring inertia J_ring"),
    "I_L": (None, "kg.m2", "load inertia of eq (35) referred to the ring: m r^2 / i0^2"),
    "G1": (None, "rad/s2", "G[1] of eq (44): -T_TI_nom / I_R"),
    "G2": (None, "rad/s2", "G[2] of eq (44): T_TI_nom / I_L"),
    "H11": (14.8, "rad/s2", "H of section V.B"),
    "H12": (0.0, "rad/s2", "H of section V.B"),
    "H21": (0.0, "rad/s2", "H of section V.B"),
    "H22": (28.55, "rad/s2", "H of section V.B"),
    "kappa_2": (250.0, "1/s", "decay rate implied by the paper's kappa_1, L, e_lim via (57)=(59)"),
    "omega_inf": (1.0, "1", "||omega||_inf, normalised as in eq (44)"),
}


@dataclass(frozen=True)
class ObserverParameters:
    """Resolved scalar parameters of the observer problem (SI units)."""

    values: tuple  # tuple[tuple[str, float], ...] in PARAMETERS order
    sources: tuple  # tuple[tuple[str, str], ...]: name -> 'default' | 'derived' | 'given'

    def __getitem__(self, name: str) -> float:
        return dict(self.values)[name]

    def as_dict(self) -> dict[str, float]:
        return dict(self.values)

    def source(self, name: str) -> str:
        return dict(self.sources)[name]


def kappa2_from_convergence_time(t_conv: float, fraction: float = 0.02) -> float:
    """Decay rate so that |e| falls to `fraction` of its initial value in `t_conv` seconds.

    |e(t)| <= |e(0)| exp(-kappa_2 t) by (56) without disturbance, so kappa_2 = ln(1/f) / t.
    """
    if not t_conv > 0:
        raise UsageError(f"convergence time must be positive, got {t_conv}")
    if not 0 < fraction < 1:
        raise UsageError(f"settling fraction must lie in (0, 1), got {fraction}")
    return math.log(1.0 / fraction) / t_conv


def resolve_parameters(given: Mapping[str, float]) -> ObserverParameters:
    """Fill in defaults and derived values; reject unknown names and non-physical values."""
    unknown = sorted(set(given) - set(PARAMETERS))
    if unknown:
        raise UsageError(f"unknown observer parameter(s): {', '.join(unknown)}",
                         notes=(f"known: {', '.join(PARAMETERS)}",))
    v: dict[str, float] = {}
    src: dict[str, str] = {}
    for name, (default, _unit, _why) in PARAMETERS.items():
        if name in given:
            v[name], src[name] = float(given[name]), "given"
        elif default is not None:
            v[name], src[name] = default, "default"
    _require_positive(v, ("i0", "m_vehicle", "r_wheel", "J_ring", "k_TI"))
    _require_nonnegative(v, ("C_TI",))
    _derive(v, src, "T_TI_nom", lambda: PAPER_TORQUE_ERROR / (PAPER_ERROR_FACTOR * v["i0"]))
    _derive(v, src, "I_R", lambda: v["J_ring"])
    _derive(v, src, "I_L", lambda: v["m_vehicle"] * v["r_wheel"] ** 2 / v["i0"] ** 2)
    _require_positive(v, ("I_R", "I_L"))
    if v["T_TI_nom"] == 0 or not math.isfinite(v["T_TI_nom"]):
        raise UsageError("T_TI_nom must be a nonzero finite torque: z = T_TI / T_TI_nom and "
                         "A, B, G of eq (44) divide or multiply by it")
    _derive(v, src, "G1", lambda: -v["T_TI_nom"] / v["I_R"])
    _derive(v, src, "G2", lambda: v["T_TI_nom"] / v["I_L"])
    _require_positive(v, ("kappa_2", "omega_inf"))
    for name in ("H11", "H12", "H21", "H22", "G1", "G2"):
        if not math.isfinite(v[name]):
            raise UsageError(f"observer parameter {name} = {v[name]} is not finite")
    order = tuple(PARAMETERS)
    return ObserverParameters(tuple((n, v[n]) for n in order), tuple((n, src[n]) for n in order))


def _derive(v: dict, src: dict, name: str, rule) -> None:
    if name not in v:
        v[name], src[name] = float(rule()), "derived"


def _require_positive(v: Mapping[str, float], names) -> None:
    for name in names:
        if not (v[name] > 0 and math.isfinite(v[name])):
            raise UsageError(f"observer parameter {name} must be positive and finite, "
                             f"got {v[name]}")


def _require_nonnegative(v: Mapping[str, float], names) -> None:
    for name in names:
        if not (v[name] >= 0 and math.isfinite(v[name])):
            raise UsageError(f"observer parameter {name} must be non-negative, got {v[name]}")


# ---------------------------------------------------------------- the problem
@dataclass(frozen=True)
class ObserverProblem:
    """Matrices of eq (44) and the data of the LMI problem (58)-(60)."""

    A: tuple  # (k/T, -k/T), row
    B: tuple  # (C/T, -C/T), row
    G: tuple  # (G1, G2), column
    H: tuple  # ((H11, H12), (H21, H22))
    kappa_2: float
    omega_inf: float
    T_TI_nom: float
    i0: float
    noise: tuple = ()  # () : fitness (60) as printed; (sigma_y1, sigma_y2, sigma_F1, sigma_F2):
    #                    the noise-aware criterion e_lim(59)^2 + var_noise (dste_noise.py)
    Ts: float = 1e-3  # the DSTE's sample period (noise criterion)

    @property
    def A_(self) -> np.ndarray:
        return np.array(self.A, dtype=float)

    @property
    def B_(self) -> np.ndarray:
        return np.array(self.B, dtype=float)

    @property
    def G_(self) -> np.ndarray:
        return np.array(self.G, dtype=float)

    @property
    def H_(self) -> np.ndarray:
        return np.array(self.H, dtype=float)

    @property
    def capacity(self) -> float:
        """max over L of (L G - L H H^T L^T) = G^T (H H^T)^-1 G / 4: the largest feasible
        kappa_1 + kappa_2 of the second LMI of (58)."""
        M = self.H_ @ self.H_.T
        return float(self.G_ @ np.linalg.solve(M, self.G_)) / 4.0


def build_problem(params: ObserverParameters) -> ObserverProblem:
    """A, B, G, H of eq (44) from the parameters; reject singular G or H and infeasible kappa_2."""
    p = params.as_dict()
    T = p["T_TI_nom"]
    G = np.array([p["G1"], p["G2"]])
    H = np.array([[p["H11"], p["H12"]], [p["H21"], p["H22"]]])
    if not np.any(G):
        raise UsageError("G is singular (G1 = G2 = 0): no gain L can make L*G positive, so "
                         "(51) and the LMIs of (58) have no solution",
                         notes=("G = [-T_TI_nom/I_R, T_TI_nom/I_L]^T; check T_TI_nom, I_R, I_L "
                                "or the G1/G2 overrides",))
    if abs(np.linalg.det(H)) <= 1e-12 * max(1.0, float(np.abs(H).max()) ** 2):
        raise UsageError(f"H = {H.tolist()} is singular: a disturbance direction is missing "
                         "and the problem (58)-(60) is degenerate; give a nonsingular H")
    problem = ObserverProblem(
        A=(p["k_TI"] / T, -p["k_TI"] / T), B=(p["C_TI"] / T, -p["C_TI"] / T),
        G=tuple(float(g) for g in G), H=tuple(tuple(float(h) for h in row) for row in H),
        kappa_2=p["kappa_2"], omega_inf=p["omega_inf"], T_TI_nom=T, i0=p["i0"])
    check_kappa2_feasible(problem)
    return problem


def check_kappa2_feasible(problem: ObserverProblem) -> None:
    """kappa_1 > 0 and the second LMI of (58) exist iff kappa_2 < G^T (H H^T)^-1 G / 4."""
    cap = problem.capacity
    if not problem.kappa_2 < cap:
        raise UsageError(
            f"kappa_2 = {problem.kappa_2:.6g} 1/s is infeasible: the LMIs of (58) need "
            f"kappa_1 + kappa_2 <= max_L (L*G - L*H*H^T*L^T) = G^T (H H^T)^-1 G / 4 = "
            f"{cap:.6g} 1/s, and kappa_1 > 0",
            notes=(f"choose kappa_2 < {cap:.6g} (a convergence time longer than "
                   f"{math.log(50) / cap:.3g} s to 2 %)",))


# ---------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class Evaluation:
    """Every figure of merit of one candidate (kappa_1, L)."""

    kappa_1: float
    L: tuple
    LG: float
    LH: tuple
    e_lim: float  # eq (59)
    bound: float  # eq (57), a bound on e(inf)^2
    fitness: float  # eq (60)
    margin_51: float  # L*G - kappa_1 - kappa_2 (also the first LMI of (58))
    lmi2_min_eig: float  # smallest eigenvalue of the 3x3 block of (58)
    schur_margin: float  # L*G - kappa_1 - kappa_2 - |L*H|^2

    @property
    def feasible(self) -> bool:
        return self.kappa_1 > 0 and self.margin_51 >= 0 and self.lmi2_min_eig >= 0


def lmi_matrices(problem: ObserverProblem, kappa_1: float, L) -> tuple[np.ndarray, np.ndarray]:
    """The two symmetric matrices of (58): the 1x1 block and the 3x3 block."""
    L = np.asarray(L, dtype=float)
    s = float(L @ problem.G_) - kappa_1 - problem.kappa_2
    a = L @ problem.H_
    m2 = np.eye(3)
    m2[0, 0] = s
    m2[0, 1:] = a
    m2[1:, 0] = a
    return np.array([[s]]), m2


def evaluate(problem: ObserverProblem, kappa_1: float, L) -> Evaluation:
    """Exact (eigenvalue) evaluation of the constraints, bounds and fitness at one point."""
    L = np.asarray(L, dtype=float)
    H = problem.H_
    LG = float(L @ problem.G_)
    a = L @ H
    m1, m2 = lmi_matrices(problem, kappa_1, L)
    lam = float(np.linalg.eigvalsh(H.T @ np.outer(L, L) @ H).max())
    w2 = problem.omega_inf ** 2
    bound = w2 * lam / (4.0 * kappa_1 * problem.kappa_2) if kappa_1 > 0 else math.inf
    e_lim = problem.omega_inf * abs(a.sum()) / LG if LG > 0 else math.inf
    return Evaluation(
        kappa_1=float(kappa_1), L=tuple(float(x) for x in L), LG=LG,
        LH=tuple(float(x) for x in a), e_lim=e_lim, bound=bound,
        fitness=float(criterion(problem, np.array([bound]), np.array([e_lim]), L[None, :])[0]),
        margin_51=float(m1[0, 0]), lmi2_min_eig=float(np.linalg.eigvalsh(m2).min()),
        schur_margin=float(m1[0, 0] - a @ a))


def evaluate_batch(problem: ObserverProblem, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fitness (60) and constraint violation for rows X = (kappa_1, l1, l2).

    The violation is max(0, -smallest eigenvalue) over both LMIs of (58), divided by kappa_2 so
    that it is dimensionless; it is 0 exactly where the point is feasible (kappa_1 > 0 too).
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    k1, L = X[:, 0], X[:, 1:3]
    LG = L @ problem.G_
    a = L @ problem.H_
    s = LG - k1 - problem.kappa_2
    m2 = np.broadcast_to(np.eye(3), (len(X), 3, 3)).copy()
    m2[:, 0, 0] = s
    m2[:, 0, 1:] = a
    m2[:, 1:, 0] = a
    lam2 = np.linalg.eigvalsh(m2)[:, 0]
    worst = np.minimum(np.minimum(s, lam2), k1)
    violation = np.maximum(0.0, -worst) / problem.kappa_2
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = problem.omega_inf ** 2 * np.einsum("ij,ij->i", a, a) / (4 * k1 * problem.kappa_2)
        e_lim = problem.omega_inf * np.abs(a.sum(axis=1)) / LG
        fitness = criterion(problem, bound, e_lim, L)
    fitness = np.where((violation > 0) | ~np.isfinite(fitness), np.inf, fitness)
    return fitness, violation


def criterion(problem: ObserverProblem, bound, e_lim, L) -> np.ndarray:
    """The GA's cost: fitness (60) as printed, |bound(57) - e_lim(59)|, or, when the problem
    carries the noise of the DSTE's inputs, e_lim(59)^2 + the error variance from that noise."""
    if not problem.noise:
        return np.abs(bound - e_lim)
    from .dste_noise import noise_variance_batch

    return e_lim ** 2 + noise_variance_batch(problem, L, problem.noise, problem.Ts)


def best_kappa1(problem: ObserverProblem, L, kappa1_range: tuple) -> float | None:
    """The kappa_1 in range that minimises (60) for a fixed L while keeping (58) feasible.

    bound (57) falls as 1/kappa_1 and e_lim (59) does not depend on kappa_1, so (60) is zero at
    kappa_1* = ||omega||^2 |LH|^2 / (4 kappa_2 e_lim) and grows monotonically away from it; the
    feasible kappa_1 for this L are those up to L*G - kappa_2 - |LH|^2 (Schur complement of the
    second LMI). The answer is kappa_1* clipped to that interval, or None if it is empty.
    """
    L = np.asarray(L, dtype=float)
    LG = float(L @ problem.G_)
    a = L @ problem.H_
    n2 = float(a @ a)
    top = LG - problem.kappa_2 - n2
    lo, hi = kappa1_range
    hi = min(hi, top - 1e-12 * max(1.0, abs(LG)))
    if LG <= 0 or hi < lo:
        return None
    e_lim = problem.omega_inf * abs(a.sum()) / LG
    star = math.inf if e_lim == 0 else problem.omega_inf ** 2 * n2 / (4 * problem.kappa_2 * e_lim)
    return float(min(max(star, lo), hi))


# ---------------------------------------------------------------- the search box
@dataclass(frozen=True)
class Box:
    """Bounds of (kappa_1, l1, l2); the GA's initial range and the search domain."""

    kappa_1: tuple
    l1: tuple
    l2: tuple

    @property
    def rows(self) -> tuple:
        return (self.kappa_1, self.l1, self.l2)


def feasible_box(problem: ObserverProblem, kappa1_floor_ratio: float = 1e-6) -> Box:
    """The bounding box of the feasible set of (58), computed exactly.

    L*G - L*M*L^T >= kappa_1 + kappa_2 (M = H H^T) is the ellipse
    (L - L0) M (L - L0)^T <= cap - kappa_1 - kappa_2 with L0 = M^-1 G / 2, so l_i lies within
    L0_i +- sqrt((cap - kappa_2) (M^-1)_ii) and kappa_1 within (0, cap - kappa_2]. The lower
    end of kappa_1 (searched on a log scale) is kappa1_floor_ratio * kappa_2.
    """
    M = problem.H_ @ problem.H_.T
    Minv = np.linalg.inv(M)
    L0 = Minv @ problem.G_ / 2.0
    r2 = problem.capacity - problem.kappa_2
    half = np.sqrt(r2 * np.diag(Minv))
    return Box(kappa_1=(kappa1_floor_ratio * problem.kappa_2, r2),
               l1=(float(L0[0] - half[0]), float(L0[0] + half[0])),
               l2=(float(L0[1] - half[1]), float(L0[1] + half[1])))


def replace_box(box: Box, **ranges) -> Box:
    """A box with some rows replaced by user ranges (lo, hi); checks lo <= hi, kappa_1 > 0."""
    rows = {"kappa_1": box.kappa_1, "l1": box.l1, "l2": box.l2}
    for name, rng in ranges.items():
        if rng is None:
            continue
        lo, hi = float(rng[0]), float(rng[1])
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise UsageError(f"range of {name} must be two finite numbers LO <= HI, got {rng}")
        if name == "kappa_1" and lo <= 0:
            raise UsageError(f"kappa_1 must be positive (eq (50)): range {lo}..{hi}")
        rows[name] = (lo, hi)
    return Box(**rows)
