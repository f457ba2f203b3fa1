"""Independent answers for the lever drivetrains of tests/corpus/Levers.mo: each model as a
reduced ODE on the null space of its kinematic constraints, integrated by scipy.

Node angles phi = K q, with K a basis of the null space of the lever (and housing) rows; the
mass matrix is K^T diag(J) K and the generalized forces K^T T (T the torques acting on the
nodes: sources, viscous losses, brakes, spring-dampers, the sampled PI's held output). The
start values the model gives fix q and dq/dt; they are consistent with the lever, so any
selection of states starts from the same point.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import null_space

TWO_PI_4 = 2 * 3.14159265358979 * 4  # the frequency as the .mo files write it


def planetary(sun, carrier, ring, ratio):
    """(1 + ratio)*carrier = sun + ratio*ring."""
    return {carrier: 1 + ratio, sun: -1.0, ring: -ratio}


def ravigneaux(sun1, sun2, carrier, ring, i1=-3.179, i2=2.342):
    return ({sun1: 1.0, ring: -i1, carrier: -(1 - i1)}, {sun2: 1.0, ring: -i2, carrier: -(1 - i2)})


@dataclass(frozen=True)
class PI:
    node: str  # the measured speed
    target: float
    k: float
    Ti: float
    Ts: float
    drives: str  # the node the output torque acts on
    sign: float = 1.0


@dataclass(frozen=True)
class Lever:
    J: dict  # node -> inertia
    rows: tuple  # constraints: {node: coefficient}, sum(coefficient*phi) = 0
    w0: dict  # the start values of the speeds the model gives
    phi0: dict = field(default_factory=dict)
    torque: object = None  # (t, w: dict) -> {node: torque}
    springs: tuple = ()  # (a, b, c, d): tau = c*(phi_b - phi_a) + d*(w_b - w_a), +tau on a
    pi: PI | None = None
    stop: float = 1.0

    @functools.cached_property
    def nodes(self):
        return list(self.J)

    @functools.cached_property
    def K(self):
        if not self.rows:
            return np.eye(len(self.nodes))
        C = np.array([[r.get(n, 0.0) for n in self.nodes] for r in self.rows])
        return null_space(C)

    def start(self, given: dict):
        """q (or dq/dt) from the given node values: they must determine it."""
        rows = [self.nodes.index(n) for n in given]
        A, b = self.K[rows], np.array(list(given.values()), dtype=float)
        q, *_ = np.linalg.lstsq(A, b, rcond=None)
        assert np.allclose(A @ q, b, atol=1e-12) and np.linalg.matrix_rank(A) == self.K.shape[1]
        return q

    def node_torques(self, t, phi, w, y):
        T = dict.fromkeys(self.nodes, 0.0)
        for n, tau in (self.torque(t, dict(zip(self.nodes, w))) if self.torque else {}).items():
            T[n] += tau
        for a, b, c, d in self.springs:
            ia, ib = self.nodes.index(a), self.nodes.index(b)
            tau = c * (phi[ib] - phi[ia]) + d * (w[ib] - w[ia])
            T[a] += tau
            T[b] -= tau
        if self.pi:
            T[self.pi.drives] += self.pi.sign * y
        return np.array([T[n] for n in self.nodes])

    def solve(self, t_eval):
        K, n = self.K, self.K.shape[1]
        Minv = np.linalg.inv(K.T @ np.diag([self.J[m] for m in self.nodes]) @ K)
        phi0 = {m: self.phi0.get(m, 0.0) for m in self.nodes if m in self.phi0} or \
            {m: 0.0 for m in self.w0}
        s = np.concatenate([self.start(phi0), self.start(self.w0)])

        def rhs(t, s, y):
            return np.concatenate([s[n:], Minv @ (K.T @ self.node_torques(t, K @ s[:n],
                                                                        K @ s[n:], y))])

        t_eval = np.asarray(t_eval, dtype=float)
        ticks = [0.0, self.stop] if not self.pi else \
            list(np.arange(0, round(self.stop / self.pi.Ts) + 1) * self.pi.Ts) + [self.stop]
        out = np.zeros((2 * n, len(t_eval)))
        ys = np.zeros(len(t_eval))
        x = y = 0.0
        for t0, t1 in zip(ticks[:-1], ticks[1:]):
            if self.pi:  # the tick at t0: e from the speed at t0, the output held until t1
                e = self.pi.target - (K @ s[n:])[self.nodes.index(self.pi.node)]
                x = x + self.pi.Ts / self.pi.Ti * e
                y = self.pi.k * (e + x)
            if t1 <= t0:
                continue
            inside = (t_eval >= t0) & ((t_eval < t1) | (t1 == ticks[-1]))
            sol = solve_ivp(rhs, (t0, t1), s, args=(y,), t_eval=t_eval[inside], method="DOP853",
                            rtol=1e-12, atol=1e-12, dense_output=True)
            out[:, inside] = sol.y
            ys[inside] = y
            s = sol.sol(t1)
        phi, w = K @ out[:n], K @ out[n:]
        res = {f"{m}.w": w[i] for i, m in enumerate(self.nodes)}
        res.update({f"{m}.phi": phi[i] for i, m in enumerate(self.nodes)})
        if self.pi:
            res["pi.y"] = ys
        return res


def _brake(mu, w_small, fn):
    return lambda w: -mu * fn * math.tanh(w / w_small)


SIMPLE = (planetary("sun", "carrier", "ring", 2.6),)  # sun, carrier and ring inertias
LEVERS = {
    "PlanetaryStartsOnAll": Lever(
        J={"sun": 0.05, "carrier": 0.4, "ring": 0.2}, rows=SIMPLE,
        w0={"sun": -16, "carrier": 10, "ring": 20},
        torque=lambda t, w: {"sun": 2, "carrier": 5, "ring": -0.3 * w["ring"]}),
    "PlanetaryStartsOnTwo": Lever(
        J={"sun": 0.05, "carrier": 0.4, "ring": 0.2}, rows=SIMPLE,
        w0={"carrier": 10, "ring": 20}, phi0={"carrier": 0.2, "ring": -0.1},
        torque=lambda t, w: {"sun": 2 * math.sin(3 * t), "carrier": 5, "ring": -0.3 * w["ring"]}),
    "PlanetaryEngineShaft": Lever(
        J={"engine": 0.2, "mg1": 0.05, "carrier": 0.02, "ring": 0.05, "vehicle": 4},
        rows=(planetary("mg1", "carrier", "ring", 2.6),),
        w0={"engine": 10, "carrier": 10, "ring": 20, "vehicle": 20},
        springs=(("engine", "carrier", 618, 10), ("ring", "vehicle", 2864, 15)),
        torque=lambda t, w: {"engine": 40, "mg1": -8, "vehicle": -1.2 * w["vehicle"]}),
    "RavigneauxStartsOnTwo": Lever(
        J={"mg1": 0.05, "mg2": 0.07, "carrier": 0.3, "ring": 0.5},
        rows=ravigneaux("mg1", "mg2", "carrier", "ring"), w0={"carrier": 20, "ring": 30},
        torque=lambda t, w: {"mg1": 19.3, "mg2": 60 + 20 * math.sin(TWO_PI_4 * t),
                             "ring": -2 * w["ring"]}),
    "RavigneauxEngineShaft": Lever(
        J={"mg1": 0.05, "mg2": 0.07, "carrier": 0.02, "ring": 0.05, "engine": 0.2, "vehicle": 4},
        rows=ravigneaux("mg1", "mg2", "carrier", "ring"),
        w0={"carrier": 20, "ring": 30, "engine": 20, "vehicle": 30},
        springs=(("engine", "carrier", 618, 10), ("ring", "vehicle", 2864, 15)),
        torque=lambda t, w: {"mg1": 19.3, "mg2": 60 + 20 * math.sin(TWO_PI_4 * t),
                             "vehicle": -80}),
    "PlanetaryRingBrake": Lever(
        J={"sun": 0.05, "carrier": 0.4, "ring": 0.2}, rows=SIMPLE,
        w0={"sun": -20, "carrier": 5, "ring": 14.6153846153846},
        torque=lambda t, w: {"carrier": 3, "ring": _brake(0.3, 0.5, 400 * t)(w["ring"])}),
    "PlanetarySampledPI": Lever(
        J={"mg1": 0.05, "engine": 0.25, "ring": 1.5},
        rows=(planetary("mg1", "engine", "ring", 2.6),),
        w0={"engine": 10, "ring": 12},
        torque=lambda t, w: {"engine": 20, "ring": -0.5 * w["ring"]},
        pi=PI("engine", 15, k=0.8, Ti=0.05, Ts=0.01, drives="mg1")),
    "RavigneauxBrakePI": Lever(
        J={"mg1": 0.05, "mg2": 0.07, "carrier": 0.3, "ring": 0.5},
        rows=ravigneaux("mg1", "mg2", "carrier", "ring"), w0={"carrier": 20, "ring": 30},
        torque=lambda t, w: {"mg1": _brake(0.3, 2, 50 * t)(w["mg1"]), "ring": -1 * w["ring"]},
        pi=PI("ring", 25, k=2, Ti=0.2, Ts=0.02, drives="mg2")),
    "CompoundPlanetary": Lever(
        J={"mg1": 0.05, "engine": 0.25, "drive": 2, "mg2": 0.08, "housing": 1.0},
        rows=(planetary("mg1", "engine", "drive", 2.6), planetary("mg2", "drive", "housing", 2.3),
              {"housing": 1.0}),
        w0={"engine": 12, "drive": 18},
        torque=lambda t, w: {"engine": 30, "mg1": -5, "mg2": 4, "drive": -0.8 * w["drive"]}),
}


@functools.lru_cache(maxsize=None)
def _reference(name: str, t_key: bytes):
    return LEVERS[name].solve(np.frombuffer(t_key))


def reference(name: str, var: str):
    """f(t) for one variable of one lever model."""
    return lambda t: _reference(name, np.ascontiguousarray(t, dtype=float).tobytes())[var]
