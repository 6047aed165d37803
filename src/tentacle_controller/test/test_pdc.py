"""The PDC law (21), (23), (31), the inverse of (23) and the energy of (25), against numbers worked
by hand for the default robot of PHYSICS.md: a = 0.02 m, b = 0.01 m, r = 20 (b/r = 5e-4 m),
J = 5e-6 kg m^2, B = 2e-5 N m s/rad, EI = 0.157 N m^2, L = 0.5 m, torque limit 0.06 x 5 = 0.3 N m.
"""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tentacle_controller.pdc import (
    PdcGains,
    PdcLaw,
    boundary_energy,
    coupled_steady_state_error,
    effective_boundary_gains,
    gains_for_impedance,
    pdc_torque,
    predicted_final_angle,
    steady_state_error,
    validate_gain,
)
from tentacle_msgs_py import ContractError
from tentacle_msgs_py.robot import Actuator, RobotDescription

ACT = Actuator()
EI, L = 0.157, 0.5


# --- (21) ------------------------------------------------------------------------------------
def test_law_by_hand():
    # y' = 0.1, y'_d = 0.2, y_t' = 0.5, F = 10 N, kp 0.38, kd 0.04, kc 3e-3:
    # tau = -0.38 (0.1 - 0.2) - 0.04 * 0.5 - 3e-3 * 10 = 0.038 - 0.02 - 0.03 = -0.012 N m
    tau, sat = pdc_torque(0.1, 0.5, 10.0, 0.2, 0.38, 0.04, 3e-3, 0.3)
    assert_allclose(tau, -0.012, rtol=1e-12)
    assert not sat


def test_law_vectorised_and_saturated():
    # joint 0: -0.38 (1.0 - 0) = -0.38 -> clipped to -0.3; joint 1: -2 (0 - 0.1) - 0 - 0 = 0.2
    # joint 2: -0 - 1.0 * 0.5 - 0 = -0.5 -> limit 0.4 -> -0.4
    tau, sat = pdc_torque([1.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [0.0, 0.1, 0.0],
                          [0.38, 2.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.3, 0.3, 0.4])
    assert_allclose(tau, [-0.3, 0.2, -0.4], rtol=1e-12)
    assert sat.tolist() == [True, False, True]


def test_tension_coupling_sign():
    # positive tension with kc > 0 lowers the motor torque: the motor yields to the rod
    tau, _ = pdc_torque(0.0, 0.0, 2.0, 0.0, 0.38, 0.04, 3e-3)
    assert_allclose(tau, -6e-3)


# --- gains -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name,value", [("kp", -0.1), ("kd", math.nan), ("kc", math.inf),
                                        ("kp", -math.inf)])
def test_gains_refuse_bad_values_naming_them(name, value):
    with pytest.raises(ContractError, match=name) as exc:
        PdcGains(**{name: value})
    assert str(value) in str(exc.value) or "not finite" in str(exc.value)


def test_gains_paper_defaults_and_replace():
    g = PdcGains.paper(ACT)
    assert (g.kp, g.kd) == (0.38, 0.04)
    assert_allclose(g.kc, 6 * 0.01 / 20)  # 6 b/r = 3e-3 m
    assert PdcGains.paper(ACT, coupled=False).kc == 0.0
    assert g.replace(kd=0.1).kd == 0.1
    with pytest.raises(ContractError, match="-1"):
        g.replace(kp=-1.0)
    with pytest.raises(ContractError, match="kq"):
        g.replace(kq=1.0)
    with pytest.raises(ContractError, match="above the limit"):
        validate_gain(200.0, what="kp", hi=100.0)
    with pytest.raises(ContractError):
        validate_gain(True, what="kp")  # type: ignore[arg-type]


# --- (23) ------------------------------------------------------------------------------------
def test_effective_gains_uncoupled_by_hand():
    # kc = 0: c = b/r = 5e-4 m
    # Kp = 0.02 * 0.38 / 5e-4 = 0.0076 / 5e-4 = 15.2 N m/rad
    # Kd = (2e-5 * 20 * 4e-4 / 0.01 + 0.02 * 0.04) / 5e-4 = (1.6e-5 + 8e-4) / 5e-4 = 1.632
    # Jeff = (5e-6 * 20 * 4e-4 / 0.01) / 5e-4 = 4e-6 / 5e-4 = 8e-3 kg m^2 (= J (ra/b)^2 = 5e-6*1600)
    Kp, Kd, Jeff = effective_boundary_gains(PdcGains(0.38, 0.04, 0.0), ACT)
    assert_allclose([Kp, Kd, Jeff], [15.2, 1.632, 8e-3], rtol=1e-12)


def test_effective_gains_coupled_by_hand():
    # kc = 6 b/r = 3e-3: c = 3.5e-3 m, everything divided by 7 relative to kc = 0
    # Kp = 0.0076 / 3.5e-3 = 2.171428..., Kd = 8.16e-4 / 3.5e-3 = 0.233142..., Jeff = 4e-6/3.5e-3
    Kp, Kd, Jeff = effective_boundary_gains(PdcGains(0.38, 0.04, 3e-3), ACT)
    assert_allclose([Kp, Kd, Jeff], [15.2 / 7, 1.632 / 7, 8e-3 / 7], rtol=1e-12)


# --- inverse of (23) -------------------------------------------------------------------------
def test_inverse_by_hand():
    # want Kp = 10, Kd = 1, Jeff = 4e-3 (half the uncoupled inertia):
    # c = J r a^2 / (b Jeff) = 4e-6 / 4e-3 = 1e-3 m -> kc = 1e-3 - 5e-4 = 5e-4 m
    # kp = Kp c / a = 10 * 1e-3 / 0.02 = 0.5; kd = (Kd c - B r a^2/b)/a = (1e-3 - 1.6e-5)/0.02
    #    = 0.0492
    g = gains_for_impedance(10.0, 1.0, 4e-3, ACT)
    assert_allclose([g.kp, g.kd, g.kc], [0.5, 0.0492, 5e-4], rtol=1e-12)
    assert_allclose(effective_boundary_gains(g, ACT), [10.0, 1.0, 4e-3], rtol=1e-12)


def test_inverse_round_trip_paper_gains():
    for g in (PdcGains(0.38, 0.04, 0.0), PdcGains(0.38, 0.04, 3e-3), PdcGains(0.0, 0.0, 0.1)):
        back = gains_for_impedance(*effective_boundary_gains(g, ACT), ACT)
        assert_allclose([back.kp, back.kd, back.kc], [g.kp, g.kd, g.kc], rtol=1e-9, atol=1e-15)


def test_inverse_unreachable():
    # Jeff above J (ra/b)^2 = 8e-3 needs kc < 0
    with pytest.raises(ContractError, match=r"Jeff: 0.01 kg m\^2 needs kc"):
        gains_for_impedance(10.0, 1.0, 0.01, ACT)
    # at Jeff = 4e-3 (c = 1e-3) the motor friction alone gives Kd = 1.6e-5 / 1e-3 = 0.016
    with pytest.raises(ContractError, match="friction alone gives Kd = 0.016"):
        gains_for_impedance(10.0, 0.01, 4e-3, ACT)
    with pytest.raises(ContractError, match="Jeff"):
        gains_for_impedance(10.0, 1.0, 0.0, ACT)
    with pytest.raises(ContractError, match="Kp"):
        gains_for_impedance(-1.0, 1.0, 4e-3, ACT)
    with pytest.raises(ContractError, match="Kd"):
        gains_for_impedance(1.0, math.nan, 4e-3, ACT)
    with pytest.raises(ContractError, match="motor inertia J is 0"):
        gains_for_impedance(1.0, 1.0, 1e-3, Actuator(motor_inertia=0.0))


# --- (31) ------------------------------------------------------------------------------------
def test_steady_state_error_by_hand():
    # kc = 0: Kp L / EI = 15.2 * 0.5 / 0.157 = 48.40764...; e = -y_d / 49.40764
    yd = math.radians(10.0)
    e = float(steady_state_error(yd, 15.2, EI, L))
    assert_allclose(e, -yd / (1 + 7.6 / 0.157), rtol=1e-12)
    assert_allclose(e / yd, -0.020239, rtol=1e-4)  # "about 2 %" (PHYSICS.md)
    # kc = 6 b/r: Kp = 15.2/7 -> Kp L/EI = 6.915378; e/y_d = -1/7.915378 = -0.126336 ("about 13 %")
    e = float(steady_state_error(yd, 15.2 / 7, EI, L))
    assert_allclose(e / yd, -0.126336, rtol=1e-4)
    assert_allclose(float(predicted_final_angle(yd, 15.2 / 7, EI, L)), yd * (1 - 0.126336),
                    rtol=1e-5)
    # Kp = 0: the rod's own spring wins, error = -y_d
    assert float(steady_state_error(yd, 0.0, EI, L)) == -yd


def test_steady_state_error_bad_inputs():
    with pytest.raises(ContractError, match="EI"):
        steady_state_error(0.1, 1.0, 0.0, L)
    with pytest.raises(ContractError, match="Kp"):
        steady_state_error(0.1, -1.0, EI, L)
    with pytest.raises(ContractError, match="y_d"):
        steady_state_error(math.nan, 1.0, EI, L)
    with pytest.raises(ContractError, match="L"):
        steady_state_error(0.1, 1.0, EI, -0.5)


def test_coupled_steady_state_one_station_is_31_and_two_by_hand():
    yd = 0.2
    assert_allclose(coupled_steady_state_error([yd], [15.2], EI, [L]),
                    [float(steady_state_error(yd, 15.2, EI, L))], rtol=1e-12)
    # two stations s = (0.25, 0.5), Kp = (1, 1), EI = 0.5: C = [[0.5, 0.5], [0.5, 1]];
    # I + C Kp = [[1.5, 0.5], [0.5, 2]], det = 2.75; y_d = (0, 0.11):
    # e = -(1/2.75) [[2, -0.5], [-0.5, 1.5]] (0, 0.11) = -(1/2.75)(-0.055, 0.165) = (0.02, -0.06)
    assert_allclose(coupled_steady_state_error([0.0, 0.11], [1.0, 1.0], 0.5, [0.25, 0.5]),
                    [0.02, -0.06], rtol=1e-12)


# --- (25) ------------------------------------------------------------------------------------
def test_boundary_energy_by_hand():
    # 1/2 * 15.2 * 0.01^2 + 1/2 * 8e-3 * 0.5^2 = 7.6e-4 + 1e-3 = 1.76e-3 J
    assert_allclose(boundary_energy(0.01, 0.5, 15.2, 8e-3), 1.76e-3, rtol=1e-12)
    # + static strain (a F)^2 s / (2 EI) with F = 10 N: (0.2)^2 * 0.5 / 0.314 = 0.0636943 J
    v = boundary_energy(0.01, 0.5, 15.2, 8e-3, tension=10.0, cable_offset=0.02, EI=EI, station=L)
    assert_allclose(v, 1.76e-3 + 0.04 * 0.5 / (2 * EI), rtol=1e-12)
    with pytest.raises(ContractError, match="needs tension"):
        boundary_energy(0.0, 0.0, 1.0, 1.0, tension=1.0)


def test_energy_at_rest_equals_V_of_25():
    # at rest with the setpoint y_d, (31) gives e; the end moment M = -Kp e (24 at rest) holds
    # an arc of constant curvature M/EI; V(25) = 1/2 EI int (M/EI)^2 dx + 1/2 Kp e^2
    #        = M^2 L / (2 EI) + 1/2 Kp e^2, which the strain estimate reproduces from F = M/a
    Kp, yd = 15.2, 0.2
    e = float(steady_state_error(yd, Kp, EI, L))
    M = -Kp * e
    assert_allclose(M * L / EI, yd + e, rtol=1e-12)  # the arc's end slope is the final angle
    v = boundary_energy(e, 0.0, Kp, 8e-3, tension=M / 0.02, cable_offset=0.02, EI=EI, station=L)
    assert_allclose(v, M * M * L / (2 * EI) + 0.5 * Kp * e * e, rtol=1e-12)


# --- PdcLaw ----------------------------------------------------------------------------------
def law(**kw):
    return PdcLaw(("tip_y", "tip_z"), RobotDescription(), **kw)


def test_pdclaw_update_matches_21_and_state():
    p = law(gains={"tip_y": PdcGains(0.38, 0.04, 3e-3), "tip_z": PdcGains(0.38, 0.04, 0.0)})
    p.set_setpoints({"tip_y": 0.2})
    out = p.update(1_000_000, [0.1, 0.0], [0.5, 0.0], [10.0, 4.0])
    # tip_y as test_law_by_hand: -0.012; tip_z: -0.38*0 - 0 - 0 * 4 = 0
    assert_allclose(out.tau, [-0.012, 0.0], atol=1e-15)
    assert_allclose(out.error, [-0.1, 0.0])
    assert_allclose(p.Kp, [15.2 / 7, 15.2])
    assert_allclose(p.steady_state_error[0], -0.2 / (1 + (15.2 / 7) * L / EI), rtol=1e-12)
    assert p.steady_state_error[1] == 0.0
    # V: 1/2 (15.2/7)(0.01) + 1/2 (8e-3/7)(0.25) + (0.2)^2 0.5/(2 EI); tip_z: (0.08)^2 0.5/(2 EI)
    assert_allclose(out.V, [0.5 * 15.2 / 7 * 0.01 + 0.5 * 8e-3 / 7 * 0.25 + 0.04 * 0.5 / 0.314,
                            0.0064 * 0.5 / 0.314], rtol=1e-12)


def test_pdclaw_partial_setpoints_keep_others():
    p = law()
    p.set_setpoints({"tip_y": 0.1, "tip_z": -0.1})
    p.set_setpoints({"tip_z": 0.05})
    assert p.setpoint.tolist() == [0.1, 0.05]
    with pytest.raises(ContractError, match="mid_y"):
        p.set_setpoints({"tip_y": 0.3, "mid_y": 0.1})
    with pytest.raises(ContractError, match="nan"):
        p.set_setpoints({"tip_y": math.nan})
    assert p.setpoint.tolist() == [0.1, 0.05]  # refused changes are atomic


def test_no_spike_after_a_gap():
    """A 2 s pause in the samples, the rod moved meanwhile: the first torque after the gap is
    exactly (21) of that sample (rate from the driver), not a finite difference over the gap."""
    g = PdcGains(0.38, 0.04, 3e-3)
    p = law(gains={"tip_y": g, "tip_z": g})
    p.set_setpoints({"tip_y": 0.1})
    dt = 1_000_000
    taus = []
    for k in range(100):  # at rest at 0.05 rad, 1 kHz
        taus.append(p.update(k * dt, [0.05, 0.0], [0.0, 0.0], [1.0, 0.0]).tau)
    # gap of 2 s; meanwhile the angle went from 0.05 to 0.09 rad, the driver's rate is 0.01
    after = p.update(99 * dt + 2_000_000_000, [0.09, 0.0], [0.01, 0.0], [1.0, 0.0]).tau
    # (21): -0.38 (0.09 - 0.1) - 0.04 * 0.01 - 3e-3 * 1 = 0.0038 - 0.0004 - 0.003 = 4e-4 N m
    assert_allclose(after[0], 4e-4, rtol=1e-9)
    # a derivative across the gap would have been 0.04/2 s or, worse, 0.04/1 ms = 40 rad/s:
    # -0.04 * 40 = -1.6 N m. The torque stays within the steady values' scale.
    before = taus[-1][0]  # -0.38 (0.05 - 0.1) - 3e-3 = 0.016 N m
    assert_allclose(before, 0.016, rtol=1e-9)
    assert abs(after[0]) <= abs(before)


def test_gain_change_acts_on_next_sample_without_jump_beyond_the_law():
    p = law()
    p.set_setpoints({"tip_y": 0.1})
    sample = ([0.05, 0.0], [0.2, 0.0], [2.0, 0.0])
    t1 = p.update(1, *sample).tau[0]
    p.set_gains("tip_y", PdcGains(0.5, 0.04, 3e-3))
    t2 = p.update(2, *sample).tau[0]
    # kp 0.38 -> 0.5 at the same sample: the change is exactly -(0.5 - 0.38)(0.05 - 0.1) = 6e-3
    assert_allclose(t2 - t1, 0.12 * 0.05, rtol=1e-9)
    assert_allclose(t2, -0.5 * -0.05 - 0.04 * 0.2 - 3e-3 * 2.0, rtol=1e-12)
    with pytest.raises(ContractError):
        p.set_gains("tip_y", {"kp": 1.0})  # type: ignore[arg-type]


def test_pdclaw_bad_samples():
    p = law()
    p.update(10, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ContractError, match="not after"):
        p.update(10, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ContractError, match="tension"):
        p.update(11, [0.0, 0.0], [0.0, 0.0], [math.inf, 0.0])
    # an absent joint may be NaN; its outputs are NaN
    out = p.update(12, [0.0, math.nan], [0.0, math.nan], [0.0, math.nan], present=[True, False])
    assert out.tau[0] == 0.0 and np.isnan(out.tau[1]) and not out.saturated[1]
    with pytest.raises(ContractError, match="mid_q"):
        PdcLaw(("mid_q",), RobotDescription())
    with pytest.raises(ContractError, match="not in"):
        law(gains={"mid_y": PdcGains()})


def test_pdclaw_uncabled_joint_and_two_section():
    # default robot: mid station uncabled -> the motor rests at its setpoint (F = 0), error 0
    p = PdcLaw(("mid_y", "tip_y"), RobotDescription())
    p.set_setpoints({"mid_y": 0.1, "tip_y": 0.1})
    assert p.steady_state_error[0] == 0.0
    assert_allclose(p.steady_state_error[1], -0.1 / (1 + p.Kp[1] * L / EI), rtol=1e-12)
    # both cabled: the coupled form of (31) over the y plane
    two = RobotDescription(cabled_stations=("mid", "tip"))
    q = PdcLaw(("mid_y", "tip_y"), two)
    q.set_setpoints({"mid_y": 0.05, "tip_y": 0.1})
    assert_allclose(q.steady_state_error,
                    coupled_steady_state_error([0.05, 0.1], q.Kp, EI, [0.25, 0.5]), rtol=1e-12)
