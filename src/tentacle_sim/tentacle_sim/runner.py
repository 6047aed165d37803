"""Offline closed loop (ROS-free): the rod model driven by any Python controller callable.

Sampling is the real loop's: at sample k the controller sees the measurements of sample k and
its answer is held over [t_k, t_k+1] (zero-order hold), so the measured tension it uses is the one
produced by the previous command (one sample late, as on the robot).

A controller is ``controller(t, angle, rate, tension) -> tau_m`` with (4,) arrays ordered like
JOINTS, in SI (s, rad, rad/s, N -> N m). :class:`PDCLaw` is a minimal reference of the paper's
law (21) for tests and benchmarks (the real one is tentacle_controller's).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tentacle_msgs_py.errors import ContractError
from tentacle_msgs_py.names import JOINTS
from tentacle_msgs_py.robot import RobotDescription
from tentacle_sim.hardware import SimulatedHardware
from tentacle_sim.rod import N_JOINTS, RodModel

F64 = NDArray[np.float64]
Controller = Callable[[float, F64, F64, F64], ArrayLike]


@dataclass(frozen=True)
class SimulationResult:
    """Row k is sample k: the truth at t_k and the command that answered it (held to t_k+1)."""

    t: F64  #: (N,) sample times [s]
    angle: F64  #: (N, 4) true backbone angle at the stations [rad]
    rate: F64  #: (N, 4) [rad/s]
    motor_angle: F64  #: (N, 4) [rad]
    motor_rate: F64  #: (N, 4) [rad/s]
    tension: F64  #: (N, 4) true differential tension [N]
    tip_position: F64  #: (N, 2) y(L), z(L) [m]
    tau: F64  #: (N, 4) motor torque applied over [t_k, t_k+1] [N m]
    measured_angle: F64  #: (N, 4) what the controller saw
    measured_rate: F64  #: (N, 4)
    measured_tension: F64  #: (N, 4)

    def joint(self, name: str) -> int:
        """Column of joint ``name``."""
        if name not in JOINTS:
            raise ContractError(f"unknown joint {name!r} (known: {', '.join(JOINTS)})")
        return int(JOINTS.index(name))


class PDCLaw:
    """Reference PDC law (21): ``tau_m = -kp (y' - y'_d) - kd y_t' - kc F`` per joint.

    Gains broadcast over the four joints (a zero gain set leaves a joint unpowered). Units:
    kp [N m/rad], kd [N m s/rad], kc [m], setpoint [rad].
    """

    def __init__(
        self, kp: ArrayLike, kd: ArrayLike, kc: ArrayLike, setpoint: ArrayLike = 0.0
    ) -> None:
        def arr(v: ArrayLike, what: str) -> F64:
            a = np.array(np.broadcast_to(np.asarray(v, dtype=np.float64), (N_JOINTS,)))
            if not np.all(np.isfinite(a)):
                raise ContractError(f"{what}: non-finite value in {a.tolist()}")
            return a

        self.kp = arr(kp, "kp")
        self.kd = arr(kd, "kd")
        self.kc = arr(kc, "kc")
        for name, a in (("kp", self.kp), ("kd", self.kd), ("kc", self.kc)):
            if np.any(a < 0):
                raise ContractError(f"{name}: {a.tolist()} must be >= 0")
        self.setpoint = arr(setpoint, "setpoint")
        self._nkp = -self.kp
        self._off = self.kp * self.setpoint

    def __call__(self, t: float, angle: F64, rate: F64, tension: F64) -> F64:
        return self._nkp * angle + self._off - self.kd * rate - self.kc * tension

    def effective_gains(self, robot: RobotDescription) -> tuple[F64, F64, F64]:
        """(Kp, Kd, Jeff) of (23) per joint."""
        a = np.array([x.cable_offset for x in robot.actuators])
        b = np.array([x.pulley_radius for x in robot.actuators])
        r = np.array([x.gear_ratio for x in robot.actuators])
        J = np.array([x.motor_inertia for x in robot.actuators])
        B = np.array([x.motor_friction for x in robot.actuators])
        den = self.kc + b / r
        return a * self.kp / den, (B * r * a * a / b + a * self.kd) / den, (J * r * a * a / b) / den


def run_closed_loop(
    model_or_hw: RodModel | SimulatedHardware,
    controller: Controller,
    duration: float,
    *,
    delay_samples: int = 0,
) -> SimulationResult:
    """Run ``controller`` against the model for ``duration`` s from its current state.

    With a :class:`RodModel` the controller sees the true angle, rate and tension. With a
    :class:`SimulatedHardware` it sees what a driver would decode: angle from the encoder counts
    through the transmission, rate as the backward difference of that angle, tension from the
    load-cell counts minus the known offsets; its torque goes to the amplifier as ``tau / kt``.
    ``delay_samples``: extra whole samples between a measurement and its command (0 = the real
    loop). Raises :class:`ContractError` when the controller returns a wrong shape or NaN/inf.
    """
    hw = model_or_hw if isinstance(model_or_hw, SimulatedHardware) else None
    model = hw.model if hw is not None else model_or_hw
    if not isinstance(model, RodModel):
        raise ContractError(f"model_or_hw: {type(model_or_hw).__name__} is not a RodModel")
    if not (math.isfinite(duration) and duration > 0):
        raise ContractError(f"duration: {duration} s must be finite and > 0")
    if isinstance(delay_samples, bool) or int(delay_samples) != delay_samples or delay_samples < 0:
        raise ContractError(f"delay_samples: {delay_samples!r} must be an integer >= 0")
    n = int(round(duration / model.dt))
    Y = np.empty((n, model.output_vector.shape[0]))
    TAU = np.zeros((n, N_JOINTS))
    MEAS = np.empty((n, 3, N_JOINTS)) if hw is not None else None
    t0 = model.t
    dt = model.dt
    pending = [np.zeros(N_JOINTS) for _ in range(delay_samples)]
    advance = model.advance
    if hw is not None:
        kt = np.array([a.torque_constant for a in hw.robot.actuators])
        prev_angle = hw.decode_angle(hw.latest.encoder_counts)
    for k in range(n):
        y = model.output_vector
        Y[k] = y
        t = t0 + k * dt
        if hw is None:
            tau = controller(t, y[0:4], y[4:8], y[16:20])
        else:
            raw = hw.latest
            ang = hw.decode_angle(raw.encoder_counts)
            rate = (ang - prev_angle) / dt
            prev_angle = ang
            ten = hw.decode_tension(raw.load_cell_counts)
            MEAS[k, 0] = ang  # type: ignore[index]
            MEAS[k, 1] = rate  # type: ignore[index]
            MEAS[k, 2] = ten  # type: ignore[index]
            tau = controller(t, ang, rate, ten)
        if type(tau) is not np.ndarray or tau.dtype != np.float64:
            try:
                tau = np.asarray(tau, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ContractError(f"controller at t = {t:.6f} s returned {tau!r}") from exc
        if delay_samples:
            pending.append(tau.copy())  # the controller may reuse its buffer
            tau = pending.pop(0)
        try:
            if hw is None:
                advance(tau)
                TAU[k] = tau
            else:
                if tau.shape != (N_JOINTS,) or not np.all(np.isfinite(tau)):
                    model._check_tau(tau)
                hw.step(tau / kt)
                TAU[k] = hw.applied_torque
        except ContractError as exc:
            raise ContractError(
                f"controller at t = {t - delay_samples * dt:.6f} s: {exc} (expected 4 finite "
                "torques [N m])"
            ) from None
    t_arr: F64 = t0 + dt * np.arange(n, dtype=np.float64)
    if MEAS is None:
        m_ang, m_rate, m_ten = Y[:, 0:4], Y[:, 4:8], Y[:, 16:20]
    else:
        m_ang, m_rate, m_ten = MEAS[:, 0], MEAS[:, 1], MEAS[:, 2]
    return SimulationResult(
        t=t_arr, angle=Y[:, 0:4], rate=Y[:, 4:8], motor_angle=Y[:, 8:12],
        motor_rate=Y[:, 12:16], tension=Y[:, 16:20], tip_position=Y[:, 20:22], tau=TAU,
        measured_angle=m_ang, measured_rate=m_rate, measured_tension=m_ten,
    )


def pdc_closed_loop(
    model: RodModel, law: PDCLaw
) -> tuple[F64, F64]:
    """The continuous-time loop with the PDC law evaluated inside the dynamics.

    Returns ``(A_cl, c)`` of ``x' = A_cl x + c``: the law (21) substituted with the tension of
    the motor equation at the same instant (an algebraic loop through the motor's acceleration,
    solved exactly), i.e. the boundary condition (24) with the gains (23). This is the system the
    paper's Lyapunov argument (25)-(26) and characteristic equation are about.
    """
    ss = model.state_space()
    C_ang, C_rate, C_ten = ss.C[0:4], ss.C[4:8], ss.C[16:20]
    D_ten = ss.D[16:20]
    kp, kd, kc = law.kp, law.kd, law.kc
    # tau = -kp (C_ang x - sp) - kd C_rate x - kc (C_ten x + D_ten tau)
    lhs = np.eye(N_JOINTS) + kc[:, None] * D_ten
    gx = -(kp[:, None] * C_ang + kd[:, None] * C_rate + kc[:, None] * C_ten)
    Kx = np.linalg.solve(lhs, gx)
    k0 = np.linalg.solve(lhs, kp * law.setpoint)
    return ss.A + ss.B @ Kx, ss.B @ k0
