"""The drive-shaft Kalman filter of the DCCS (PSHEV.DCCS.DriveShaftKF): its model, gain and record.

Model (ring-referred, the controller's nominal data of ControllerBase), states
    x = (phi_C, w_C, phi_R, w_R, phi_L, w_L, T_dC, T_d):
the rigid lever with the motors and the carrier as two degrees of freedom (carrier, ring),
    M*(a_C, a_R) = ((1 - i1)*T1 + (1 - i2)*T2 + T_tds + T_dC,  i1*T1 + i2*T2 - T_TI),
    M = [[J_C + sum (1 - i_k)^2 J_k, sum i_k (1 - i_k) J_k], [., J_R + sum i_k^2 J_k]],
the TI shaft T_TI = k_TI*(phi_R - phi_L) + C_TI*(w_R - w_L), and the vehicle at point B,
    I_L*a_L = T_TI - T_Lnom - T_d,
with T_dC (the B1 brake torque and the error of the TDS-torque estimate) and T_d (the load the
nominal road load T_Lnom misses: slope, mass) as random walks. Inputs u = (T1, T2, T_tds,
T_Lnom): the motors' torques from the commands through the current-loop model (the sample's
mean), the TDS torque (the mean of DamperTorque's estimates at the sample's two ends), the
nominal road load at the estimated speed; each taken as constant over the sample. The filter
starts from the steady drive before the run (DriveShaftKF).
Measurements: the two motor resolver angles, phi_k = (1 - i_k)*phi_C + i_k*phi_R, and the wheel
speed over CAN times i0 (w_L).

The design rule, stated once (no gain is tuned on a scenario's result):
- measurement noise: each resolver's quantisation plus its stated noise (estimator.py); the
  wheel speed's 0.1 km/h LSB (q^2/12) plus its 0.5 LSB jitter, times 10 because one CAN
  message is held for 10 controller samples (the filter runs at 1 ms and would otherwise count
  one message ten times); its one-message delay is not modelled (w_L changes by about 0.01 rad/s
  over 10 ms).
- process noise: white torque errors held over the sample, the TDS-torque estimate's error
  in steady firing (4 N.m rms, docs/mt.md) on the carrier, the torque sensors' stated noise
  through the lever on the ring (sqrt((i1*0.48)^2 + (i2*1.23)^2) = 3.3 N.m); random-walk rates
  500 N.m/s for T_dC (the rms rate of the B1 torque while it is released, the same pressure
  profile in every scenario) and 20 N.m/s for T_d (the road load changes slowly).
Exact discretisation at Ts (zero-order hold; Van Loan for the process noise); the gain is the
steady-state gain of the predictor-corrector form, as estimator.kalman_gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .estimator import MOTORS, TS

N_STATES = 8
STATE_NAMES = ("phi_C", "w_C", "phi_R", "w_R", "phi_L", "w_L", "T_dC", "T_d")
INPUT_NAMES = ("T1", "T2", "T_tds", "T_Lnom")


@dataclass(frozen=True)
class DrivelineSpec:
    """The controller's nominal driveline (ControllerBase) and the design noise."""

    i1: float = -3.179
    i2: float = 2.342
    i0: float = 4.044
    J1: float = 0.041
    J2: float = 0.0723
    J_C: float = 0.0039
    J_R: float = 0.0017
    m: float = 1538.0
    R_w: float = 0.31
    J_tire: float = 0.9
    n_tire: float = 2.0
    k_TI: float = 2864.0
    C_TI: float = 15.0
    sigma_tds: float = 4.0        # N.m rms, TDS-torque estimate error (steady firing)
    rate_C: float = 500.0         # N.m/s, random-walk rate of the carrier disturbance
    rate_L: float = 20.0          # N.m/s, random-walk rate of the load disturbance
    wheel_lsb: float = 0.1 / 3.6 / 0.31   # rad/s at the wheel (0.1 km/h)
    wheel_jitter_lsb: float = 0.5
    wheel_hold: int = 10          # controller samples per CAN message

    @property
    def I_L(self) -> float:
        return (self.n_tire * self.J_tire + self.m * self.R_w ** 2) / self.i0 ** 2

    @property
    def sigma_ring(self) -> float:
        """The torque sensors' stated noise through the lever onto the ring (N.m rms)."""
        return math.hypot(self.i1 * MOTORS[0].sigma_T, self.i2 * MOTORS[1].sigma_T)

    def mass_matrix(self) -> np.ndarray:
        i1, i2, J1, J2 = self.i1, self.i2, self.J1, self.J2
        m12 = i1 * (1 - i1) * J1 + i2 * (1 - i2) * J2
        return np.array([[self.J_C + (1 - i1) ** 2 * J1 + (1 - i2) ** 2 * J2, m12],
                         [m12, self.J_R + i1 ** 2 * J1 + i2 ** 2 * J2]])

    def torque_row(self) -> np.ndarray:
        """T_TI = row @ x."""
        row = np.zeros(N_STATES)
        row[[2, 4, 3, 5]] = (self.k_TI, -self.k_TI, self.C_TI, -self.C_TI)
        return row


SPEC = DrivelineSpec()


def continuous_model(s: DrivelineSpec = SPEC):
    """A, B (inputs u), G (process-noise inputs: T_tds error, ring torque error, the two
    random-walk rates) of the continuous model."""
    n = N_STATES
    mi = np.linalg.inv(s.mass_matrix())
    tti = s.torque_row()
    a = np.zeros((n, n))
    b = np.zeros((n, 4))
    g = np.zeros((n, 4))
    a[0, 1] = a[2, 3] = a[4, 5] = 1.0
    qc_x = np.zeros(n)
    qc_x[6] = 1.0
    qc_u = np.array([1 - s.i1, 1 - s.i2, 1.0, 0.0])
    qr_u = np.array([s.i1, s.i2, 0.0, 0.0])
    for row, j in ((1, 0), (3, 1)):
        a[row] = mi[j, 0] * qc_x - mi[j, 1] * tti
        b[row] = mi[j, 0] * qc_u + mi[j, 1] * qr_u
        g[row, 0], g[row, 1] = mi[j, 0], mi[j, 1]
    a[5] = tti / s.I_L
    a[5, 7] = -1.0 / s.I_L
    b[5, 3] = -1.0 / s.I_L
    g[6, 2] = g[7, 3] = 1.0
    return a, b, g


def measurement_matrix(s: DrivelineSpec = SPEC) -> np.ndarray:
    h = np.zeros((3, N_STATES))
    h[0, 0], h[0, 2] = 1 - s.i1, s.i1
    h[1, 0], h[1, 2] = 1 - s.i2, s.i2
    h[2, 5] = 1.0
    return h


def discrete_model(s: DrivelineSpec = SPEC, Ts: float = TS):
    """Phi, Gam (inputs held over the sample), Qd (process noise), H, R."""
    from scipy.linalg import expm

    a, b, g = continuous_model(s)
    n = N_STATES
    qc = Ts * np.diag([s.sigma_tds, s.sigma_ring, s.rate_C, s.rate_L]) ** 2
    van = np.zeros((2 * n, 2 * n))
    van[:n, :n] = -a
    van[:n, n:] = g @ qc @ g.T
    van[n:, n:] = a.T
    e = expm(van * Ts)
    phi = e[n:, n:].T
    qd = phi @ e[:n, n:]
    z = np.zeros((n + 4, n + 4))
    z[:n, :n] = a
    z[:n, n:] = b
    gam = expm(z * Ts)[:n, n:]
    res = MOTORS[0].resolver.variance
    lsb = s.i0 * s.wheel_lsb
    r = np.diag([res, MOTORS[1].resolver.variance,
                 lsb ** 2 * (1 / 12 + s.wheel_jitter_lsb ** 2) * s.wheel_hold])
    return phi, gam, 0.5 * (qd + qd.T), measurement_matrix(s), r


def prediction_covariance(s: DrivelineSpec = SPEC, Ts: float = TS) -> np.ndarray:
    from scipy.linalg import solve_discrete_are

    phi, _, qd, h, r = discrete_model(s, Ts)
    return solve_discrete_are(phi.T, h.T, qd, r)


def gain(s: DrivelineSpec = SPEC, Ts: float = TS) -> np.ndarray:
    """Steady-state Kalman gain K (8 x 3) of x(k) = x(k|k-1) + K*(y(k) - H*x(k|k-1))."""
    phi, _, _, h, r = discrete_model(s, Ts)
    p = prediction_covariance(s, Ts)
    return p @ h.T @ np.linalg.inv(h @ p @ h.T + r)


def torque_sd(s: DrivelineSpec = SPEC, Ts: float = TS) -> float:
    """The design's steady-state standard deviation of the T_TI estimate (N.m, ring side)."""
    _, _, _, h, _ = discrete_model(s, Ts)
    p = prediction_covariance(s, Ts)
    pf = (np.eye(N_STATES) - gain(s, Ts) @ h) @ p
    row = s.torque_row()
    return float(math.sqrt(row @ pf @ row))


def _matrix(name: str, m: np.ndarray, what: str) -> str:
    rows = ", ".join("{" + ", ".join(repr(float(v)) for v in r) + "}" for r in m)
    return f"  parameter Real {name}[{m.shape[0]}, {m.shape[1]}] = {{{rows}}} \"{what}\";"


def record_text(s: DrivelineSpec = SPEC, Ts: float = TS) -> str:
    """The record PSHEV.DCCS.DrivelineGains that DriveShaftKF reads."""
    phi, gam, _, h, _ = discrete_model(s, Ts)
    lines = [
        "within PSHEV.DCCS;",
        "// Written by `pshev tune-observer --write-driveline` (compiler/tuning/driveline.py): the",
        "// exact discrete driveline model and its steady-state Kalman gain from the sensors'",
        "// stated noise and the design rates (docs/observer.md). Do not edit by hand.",
        'record DrivelineGains "Model and Kalman gain of DriveShaftKF (states phi_C, w_C, phi_R, w_R, phi_L, w_L, T_dC, T_d)"',
        _matrix("Phi", phi, "state transition over one sample"),
        _matrix("Gam", gam, "inputs T1, T2, T_tds, T_Lnom held over the sample"),
        _matrix("H", h, "measurements phi_MG1, phi_MG2, i0*w_wheel"),
        _matrix("K", gain(s, Ts), "steady-state Kalman gain"),
        "end DrivelineGains;",
    ]
    return "\n".join(lines) + "\n"
