"""Write windcontrol's own tuning as a ROSCO DISCON.IN (the ROSCO 2.10 file layout) with its ``Cp_Ct_Cq`` file
(read back with :func:`windcontrol.io.discon_in.read_discon_in`).

ROSCO reads its parameter file by keyword (``value ! Keyword - description``), section by section; the file written
here has the 2.10 sections in ROSCO's order. What comes from windcontrol (the baseline controller of
:mod:`windcontrol.control.baseline` and the turbine file), generator-side quantities converted with the gearbox
ratio N:

=====================================  ======================================================================
DISCON.IN field                        windcontrol source
=====================================  ======================================================================
VS_ControlMode = 1, VS_ConstPower = 1  the K ω² law with constant power above rated (ROSCO's PI transitions)
VS_Rgn2K                               region-2 gain K / N³ (``turbine.k_opt_hss``) [N m s²/rad²]
VS_RtTq, VS_RtPwr, VS_RefSpd           rated torque / N, rated power, rated rotor speed × N
VS_MaxTq, VS_MaxRat, VS_MinOMSpd       torque limit (``torque_max_factor``) / N, torque rate / N, ω_min × N
VS_GenEff                              generator efficiency [%]
VS_KP, VS_KI                           region-2½ torque PI by pole placement on the rigid rotor at rated
                                       (``vs_omega_n``, ``vs_zeta``; windcontrol's own law is a fixed line)
VS_TSRopt                              λ_opt of the cp table
PC_GS_angles, PC_GS_KP, PC_GS_KI       the baseline's pitch grid and gains (gain cap included),
                                       KP = −kp/N, KI = −ki/N (ROSCO's error is ω_ref − ω on the generator side)
PC_RefSpd, PC_FinePit, PC_Switch       rated rotor speed × N, fine pitch, ``pitch_switch``
PC_MinPit, PC_MaxPit, PC_Max/MinRat    the pitch actuator's limits
F_LPFType = 1, F_LPFCornerFreq         the baseline's first-order speed filter corner [rad/s]
WE_Mode = 1 (I&I), WE_Gamma            the baseline's immersion-and-invariance estimator gain γ [m/rad]
F_WECornerFreq                         its wind-estimate low-pass corner [rad/s]
WE_BladeRadius, WE_Jtot, WE_RhoAir,    rotor radius, J_t + J_g (low-speed side), air density, N
WE_GearboxRatio
PerfFileName, PerfTableSize            the turbine's cp/ct table, written beside the file
PS_Mode = 1, PS_WindSpeeds,            the baseline's peak-shaving minimum-pitch table
PS_BldPitchMin
SD_MaxGenSpd, IPC_Vramp, PRC_*         1.2 × rated speed × N, rated wind, rated speed (modes off)
=====================================  ======================================================================

Every other field keeps the value ROSCO's tuning writes by default (SS_Mode = 0 since windcontrol has no set-point
smoother, IPC/yaw/tower/floating/flap/open-loop/start-up/shut-down/ZeroMQ/cable/structural modes off,
LoggingLevel = 0, Ext_Interface = 0). windcontrol's non-linear pitch gain (``nl_gain_speed``) has no ROSCO field and is
not exported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError

__all__ = ["DisconInExport", "vs_pi_gains", "write_discon_in"]


def _arr(v: Any, fmt: str = "{:.6e}") -> str:
    return "   ".join(fmt.format(float(x)) for x in np.atleast_1d(v))


# (section, [(key, default, description)]) in ROSCO 2.10's order; defaults as ROSCO's tuning writes them
_LAYOUT: list[tuple[str, list[tuple[str, str, str]]]] = [
    ("SIMULATION CONTROL", [
        ("LoggingLevel", "0", "0: no debug files, 1: .dbg, 2: + .dbg2, 3: + .dbg3"),
        ("DT_Out", "0", "Time step of the .dbg* files, 0: the controller's [s]"),
        ("Ext_Interface", "0", "0: standard Bladed interface, 1: OpenFAST's extended interface"),
        ("Echo", "0", "0: no echo, 1: echo the input to <RootName>.echo")]),
    ("CONTROLLER FLAGS", [
        ("F_LPFType", "1", "1: first-order, 2: second-order low-pass filter on the generator speed"),
        ("IPC_ControlMode", "0", "Individual pitch control (0: off)"),
        ("VS_ControlMode", "1", "Torque control below rated (1: k*omega^2 with PI transitions)"),
        ("VS_ConstPower", "1", "1: constant power above rated, 0: constant torque"),
        ("VS_FBP", "0", "Fixed-blade-pitch mode (0: variable pitch)"),
        ("PC_ControlMode", "1", "Blade pitch control (1: gain-scheduled PI)"),
        ("Y_ControlMode", "0", "Yaw control (0: off)"),
        ("SS_Mode", "0", "Set-point smoother (0: off)"),
        ("PRC_Mode", "0", "Power reference tracking (0: off)"),
        ("WE_Mode", "1", "Wind speed estimator (1: immersion and invariance)"),
        ("PS_Mode", "1", "Minimum-pitch saturation, peak shaving (1: on)"),
        ("SU_Mode", "0", "Start-up (0: off)"), ("SD_Mode", "0", "Shut-down (0: off)"),
        ("Fl_Mode", "0", "Floating feedback (0: off)"), ("TD_Mode", "0", "Tower damper (0: off)"),
        ("TRA_Mode", "0", "Tower resonance avoidance (0: off)"), ("Flp_Mode", "0", "Flap control (0: off)"),
        ("OL_Mode", "0", "Open-loop control (0: off)"), ("PA_Mode", "0", "Pitch actuator model (0: off)"),
        ("PF_Mode", "0", "Pitch fault (0: off)"), ("AWC_Mode", "0", "Active wake control (0: off)"),
        ("Ext_Mode", "0", "External controller (0: off)"), ("ZMQ_Mode", "0", "ZeroMQ interface (0: off)"),
        ("CC_Mode", "0", "Cable control (0: off)"), ("StC_Mode", "0", "Structural control (0: off)")]),
    ("FILTERS", [
        ("F_LPFCornerFreq", "1.5708", "Corner frequency of the generator-speed low-pass filter [rad/s]"),
        ("F_LPFDamping", "0.0", "Its damping (second-order filter only) [-]"),
        ("F_NumNotchFilts", "0", "Number of notch filters"), ("F_NotchFreqs", "0.0", "Notch frequencies [rad/s]"),
        ("F_NotchBetaNum", "0.0", "Notch numerator damping [-]"),
        ("F_NotchBetaDen", "0.0", "Notch denominator damping [-]"),
        ("F_GenSpdNotch_N", "0", "Notches on the generator speed"), ("F_GenSpdNotch_Ind", "0", "Their indices"),
        ("F_TwrTopNotch_N", "0", "Notches on the tower-top acceleration"), ("F_TwrTopNotch_Ind", "0", "Their indices"),
        ("F_SSCornerFreq", "0.6283", "Set-point smoother low-pass corner [rad/s]"),
        ("F_WECornerFreq", "0.20944", "Wind-estimate low-pass corner [rad/s]"),
        ("F_YawErr", "0.17952", "Yaw-error low-pass corner [rad/s]"),
        ("F_FlCornerFreq", "0.0 1.0", "Floating feedback filter [rad/s, -]"),
        ("F_FlHighPassFreq", "0.01042", "Floating high-pass corner [rad/s]"),
        ("F_FlpCornerFreq", "0.0 1.0", "Flap filter [rad/s, -]"),
        ("F_VSRefSpdCornerFreq", "0.20944", "Torque speed-reference low-pass corner [rad/s]")]),
    ("BLADE PITCH CONTROL", [
        ("PC_GS_n", "", "Entries of the gain schedule"), ("PC_GS_angles", "", "Schedule pitch angles [rad]"),
        ("PC_GS_KP", "", "Proportional gains [s]"), ("PC_GS_KI", "", "Integral gains [-]"),
        ("PC_GS_KD", "", "Derivative gains"), ("PC_GS_TF", "", "Derivative filter"),
        ("PC_MaxPit", "", "Maximum pitch [rad]"), ("PC_MinPit", "", "Minimum pitch [rad]"),
        ("PC_MaxRat", "", "Maximum pitch rate [rad/s]"), ("PC_MinRat", "", "Minimum pitch rate [rad/s]"),
        ("PC_RefSpd", "", "Generator speed set point of the pitch loop (high-speed side) [rad/s]"),
        ("PC_FinePit", "", "Below-rated pitch [rad]"),
        ("PC_Switch", "", "Pitch above minimum where the torque law switches [rad]")]),
    ("INDIVIDUAL PITCH CONTROL", [
        ("IPC_Vramp", "", "IPC cut-in ramp winds [m/s]"), ("IPC_SatMode", "2", "IPC saturation mode"),
        ("IPC_IntSat", "0.3", "IPC integrator saturation [rad]"), ("IPC_KP", "0.0 0.0", "IPC proportional gains"),
        ("IPC_KI", "0.0 0.0", "IPC integral gains"), ("IPC_aziOffset", "0.0 0.0", "IPC azimuth offsets [rad]"),
        ("IPC_CornerFreqAct", "0.0", "IPC actuator corner [rad/s]")]),
    ("VS TORQUE CONTROL", [
        ("VS_GenEff", "", "Generator efficiency [%]"), ("VS_ArSatTq", "", "Above-rated torque PI saturation [N m]"),
        ("VS_MaxRat", "", "Maximum torque rate (high-speed side) [N m/s]"),
        ("VS_MaxTq", "", "Maximum generator torque (high-speed side) [N m]"),
        ("VS_MinTq", "0.0", "Minimum generator torque [N m]"),
        ("VS_MinOMSpd", "", "Minimum generator speed [rad/s]"),
        ("VS_Rgn2K", "", "Region-2 gain (high-speed side) [N m/(rad/s)^2]"),
        ("VS_RtPwr", "", "Rated power [W]"), ("VS_RtTq", "", "Rated torque (high-speed side) [N m]"),
        ("VS_RefSpd", "", "Rated generator speed [rad/s]"), ("VS_n", "1", "Number of torque PI gains"),
        ("VS_KP", "", "Torque PI proportional gain [N m s/rad]"), ("VS_KI", "", "Torque PI integral gain [N m/rad]"),
        ("VS_TSRopt", "", "Power-maximising tip-speed ratio [-]")]),
    ("FIXED PITCH REGION 3 TORQUE CONTROL", [
        ("VS_FBP_n", "1", "Entries of the fixed-pitch schedule (unused, VS_FBP = 0)"),
        ("VS_FBP_U", "", "Winds [m/s]"), ("VS_FBP_Omega", "", "Generator speeds [rad/s]"),
        ("VS_FBP_Tau", "", "Generator torques [N m]")]),
    ("SETPOINT SMOOTHER", [
        ("SS_VSGain", "1.0", "Torque set-point smoother gain"),
        ("SS_PCGain", "0.001", "Pitch set-point smoother gain")]),
    ("POWER REFERENCE TRACKING", [
        ("PRC_Comm", "0", "Power rating communication"), ("PRC_R_Torque", "1.0", "Torque rating"),
        ("PRC_R_Speed", "1.0", "Speed rating"), ("PRC_R_Pitch", "1.0", "Pitch rating"),
        ("PRC_Table_n", "1", "Rating table entries"), ("PRC_R_Table", "1.0", "Ratings"),
        ("PRC_Pitch_Table", "0.0", "Pitch of each rating [rad]"), ("PRC_n", "2", "Speed table entries"),
        ("PRC_LPF_Freq", "0.07854", "Wind-estimate low-pass corner [rad/s]"),
        ("PRC_WindSpeeds", "", "Winds [m/s]"), ("PRC_GenSpeeds", "", "Generator speeds [rad/s]")]),
    ("WIND SPEED ESTIMATOR", [
        ("WE_BladeRadius", "", "Rotor radius [m]"), ("WE_CP_n", "1", "Parameters of the cp function (unused)"),
        ("WE_CP", "0.0", "cp(lambda) parameters (unused)"), ("WE_Gamma", "", "I&I adaptation gain [m/rad]"),
        ("WE_GearboxRatio", "", "Gearbox ratio [-]"), ("WE_Jtot", "", "Drive-train inertia, low-speed side [kg m^2]"),
        ("WE_RhoAir", "", "Air density [kg/m^3]"), ("PerfFileName", "", "Rotor performance tables (Cp, Ct, Cq)"),
        ("PerfTableSize", "", "Table size: pitch angles, tip-speed ratios"),
        ("WE_FOPoles_N", "2", "EKF first-order poles (unused, WE_Mode = 1)"), ("WE_FOPoles_v", "", "Their winds [m/s]"),
        ("WE_FOPoles", "-0.01 -0.01", "The poles [1/s]")]),
    ("YAW CONTROL", [
        ("Y_uSwitch", "0.0", "Wind of the yaw threshold switch [m/s]"),
        ("Y_ErrThresh", "4.0 8.0", "Yaw thresholds [deg]"),
        ("Y_Rate", "0.0087", "Yaw rate [rad/s]"), ("Y_MErrSet", "0.0", "Yaw error set point [rad]"),
        ("Y_IPC_IntSat", "0.0", "Yaw-by-IPC saturation [rad]"), ("Y_IPC_KP", "0.0", "Yaw-by-IPC Kp"),
        ("Y_IPC_KI", "0.0", "Yaw-by-IPC Ki")]),
    ("TOWER CONTROL", [
        ("TRA_ExclSpeed", "0.0", "Excluded rotor speed [rad/s]"), ("TRA_ExclBand", "0.0", "Exclusion band [rad/s]"),
        ("TRA_RateLimit", "0.0", "Reference rate limit [rad/s^2]"), ("FA_KI", "0.0", "Tower damper gain [rad s/m]"),
        ("FA_HPFCornerFreq", "0.0", "Tower damper high-pass corner [rad/s]"),
        ("FA_IntSat", "0.0", "Tower damper saturation [rad]")]),
    ("MINIMUM PITCH SATURATION", [
        ("PS_BldPitchMin_N", "", "Entries of the minimum-pitch table"), ("PS_WindSpeeds", "", "Winds [m/s]"),
        ("PS_BldPitchMin", "", "Minimum pitch [rad]")]),
    ("STARTUP", [
        ("SU_StartTime", "120.0", "Start time [s]"), ("SU_FW_MinDuration", "200.0", "Free-wheel duration [s]"),
        ("SU_RotorSpeedThresh", "", "Free-wheel speed threshold [rad/s]"),
        ("SU_RotorSpeedCornerFreq", "0.41888", "Rotor speed low-pass corner [rad/s]"),
        ("SU_LoadStages_N", "2", "Load stages"), ("SU_LoadStages", "0.2 1.0", "Stage loads [-]"),
        ("SU_LoadRampDuration", "100.0 100.0", "Ramp durations [s]"),
        ("SU_LoadHoldDuration", "200.0 100.0", "Hold durations [s]")]),
    ("SHUTDOWN", [
        ("SD_TimeActivate", "0", "Shut-down activation time [s]"), ("SD_EnablePitch", "0", "On pitch"),
        ("SD_EnableYawError", "0", "On yaw error"), ("SD_EnableGenSpeed", "0", "On generator speed"),
        ("SD_EnableTime", "0", "At a time"), ("SD_MaxPit", "0.4", "Pitch threshold [rad]"),
        ("SD_PitchCornerFreq", "0.41888", "Pitch low-pass corner [rad/s]"),
        ("SD_MaxYawError", "30.0", "Yaw error threshold [deg]"),
        ("SD_YawErrorCornerFreq", "0.41888", "Yaw error low-pass corner [rad/s]"),
        ("SD_MaxGenSpd", "", "Generator speed threshold [rad/s]"),
        ("SD_GenSpdCornerFreq", "0.41888", "Generator speed low-pass corner [rad/s]"),
        ("SD_Time", "9999.0", "Shut-down time [s]"), ("SD_Method", "1", "Shut-down method"),
        ("SD_Stage_N", "1", "Shut-down stages"), ("SD_StageTime", "1000.0", "Stage times [s]"),
        ("SD_StagePitch", "1.5708", "Stage pitch [rad]"), ("SD_MaxTorqueRate", "", "Torque rate [N m/s]"),
        ("SD_MaxPitchRate", "0.0218", "Pitch rate [rad/s]")]),
    ("Floating", [("Fl_n", "1", "Floating gains"), ("Fl_Kp", "0.0", "Nacelle velocity gain [s]"),
                  ("Fl_U", "0.0", "Their winds [m/s]")]),
    ("FLAP ACTUATION", [("Flp_Angle", "0.0", "Flap angle [rad]"), ("Flp_Kp", "0.0", "Flap Kp [s]"),
                        ("Flp_Ki", "0.0", "Flap Ki [-]"), ("Flp_MaxPit", "0.1745", "Flap limit [rad]")]),
    ("Open Loop Control", [
        ("OL_Filename", '"unused"', "Open-loop input file"), ("OL_BP_Mode", "0", "Breakpoint mode"),
        ("OL_BP_FiltFreq", "0.0", "Breakpoint filter [rad/s]"), ("Ind_Breakpoint", "0", "Breakpoint column"),
        ("Ind_BldPitch", "0 0 0", "Pitch columns"), ("Ind_GenTq", "0", "Torque column"),
        ("Ind_YawRate", "0", "Yaw rate column"), ("Ind_Azimuth", "0", "Azimuth column"),
        ("RP_Gains", "0.0 0.0 0.0 0.0", "Rotor position PID gains and Tf"),
        ("Ind_CableControl", "0", "Cable columns"), ("Ind_StructControl", "0", "Structural columns"),
        ("Ind_R_Speed", "0", "Speed rating column"), ("Ind_R_Torque", "0", "Torque rating column"),
        ("Ind_R_Pitch", "0", "Pitch rating column")]),
    ("Pitch Actuator Model", [("PA_CornerFreq", "3.14", "Pitch actuator bandwidth [rad/s]"),
                              ("PA_Damping", "0.707", "Pitch actuator damping [-]")]),
    ("Pitch Actuator Faults", [("PF_Offsets", "0.0 0.0 0.0", "Pitch offsets [rad]"),
                               ("PF_TimeStuck", "9999.0 9999.0 9999.0", "Stuck times [s]")]),
    ("Active Wake Control", [
        ("AWC_NumModes", "1", "AWC modes"),
        ("AWC_n", "1", "Azimuthal mode numbers"), ("AWC_harmonic", "1", "Harmonics"),
        ("AWC_freq", "0.05", "Frequencies [Hz]"), ("AWC_amp", "1.0", "Amplitudes [deg]"),
        ("AWC_clockangle", "0.0", "Clock angles [deg]"), ("AWC_phaseoffset", "0.0", "Phase offset [deg]"),
        ("AWC_CntrGains", "0.0 0.0", "AWC gains")]),
    ("External Controller Interface", [("DLL_FileName", '"unused"', "External library"),
                                       ("DLL_InFile", '"unused"', "Its input file"),
                                       ("DLL_ProcName", '"DISCON"', "Its procedure")]),
    ("ZeroMQ Interface", [("ZMQ_CommAddress", '"tcp://localhost:5555"', "ZeroMQ address"),
                          ("ZMQ_UpdatePeriod", "1.0", "Update period [s]"), ("ZMQ_ID", "0", "Turbine id")]),
    ("Cable Control", [("CC_Group_N", "1", "Cable groups"), ("CC_GroupIndex", "0", "First index"),
                       ("CC_ActTau", "20.0", "Actuator time constant [s]")]),
    ("Structural Controllers", [("StC_Group_N", "1", "Structural control groups"),
                                ("StC_GroupIndex", "0", "First index")]),
]


def vs_pi_gains(turbine: Any, omega_n: float, zeta: float) -> tuple[float, float]:
    """Region-2½ torque PI gains on the generator side (ROSCO's VS_KP [N m s/rad], VS_KI [N m/rad]) by pole placement
    on the rigid rotor at the rated point: δω̇_g = a δω_g − (N²/J) δQ_g with a = (∂Q_A/∂ω)/J at rated speed, fine
    pitch and the wind where the aerodynamic torque is rated; ROSCO's error is ω_ref − ω_g, so
    K_P = −(2ζω_n + a) J/N², K_I = −ω_n² J/N² (both negative, as ROSCO's)."""
    import jax

    from windcontrol.models import aero

    tp, op = turbine.params, turbine.operation
    w_r, q_r, J, N = op.rated_rotor_speed, turbine.rated_torque, tp.J_t + tp.J_g, tp.gearbox_ratio

    def qa(w: float, v: float) -> float:
        return aero.torque_aero(tp.cp_model, w, v, tp.pitch_fine, tp.radius, tp.rho)

    lo, hi = float(op.wind_cut_in), float(op.wind_cut_out)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(qa(w_r, mid)) < q_r else (lo, mid)
    a = float(jax.grad(qa)(w_r, 0.5 * (lo + hi))) / J
    b = N**2 / J
    return -(2.0 * zeta * omega_n + a) / b, -(omega_n**2) / b


@dataclass(frozen=True)
class DisconInExport:
    """What :func:`write_discon_in` wrote: ``path`` (DISCON.IN), ``perf_path`` (its Cp_Ct_Cq file) and ``fields``
    (the windcontrol-derived values by DISCON.IN keyword, SI / generator side as written)."""

    path: Path
    perf_path: Path
    fields: dict[str, Any]


def _tuned_fields(turbine: Any, ctrl: Any, perf_name: str, vs_omega_n: float, vs_zeta: float) -> dict[str, str]:
    tp, op, p, sched = turbine.params, turbine.operation, ctrl.params, ctrl.schedule
    N = tp.gearbox_ratio
    w_g = op.rated_rotor_speed * N
    n_s = int(np.asarray(p.kp).size)
    angles = float(p.sched_pitch0) + float(p.sched_dpitch) * np.arange(n_s)
    vs_kp, vs_ki = vs_pi_gains(turbine, vs_omega_n, vs_zeta)
    q_rate = op.torque_rate_max / N if op.torque_rate_max is not None else 1e9
    ps_w, ps_b = np.asarray(sched["ps_wind"]), np.asarray(sched["ps_pitch"])
    tab = tp.cp_model
    return {
        "F_LPFCornerFreq": f"{-math.log(float(p.filter_alpha)) / ctrl.dt:.6f}",
        "F_WECornerFreq": f"{-math.log(float(p.wind_alpha)) / ctrl.dt:.6f}",
        "PC_GS_n": str(n_s), "PC_GS_angles": _arr(angles),
        "PC_GS_KP": _arr(-np.asarray(p.kp) / N), "PC_GS_KI": _arr(-np.asarray(p.ki) / N),
        "PC_GS_KD": _arr(np.zeros(n_s)), "PC_GS_TF": _arr(np.zeros(n_s)),
        "PC_MaxPit": f"{tp.pitch_max:.10f}", "PC_MinPit": f"{tp.pitch_min:.10f}",
        "PC_MaxRat": f"{tp.pitch_rate_max:.10f}", "PC_MinRat": f"{-tp.pitch_rate_max:.10f}",
        "PC_RefSpd": f"{w_g:.8f}", "PC_FinePit": f"{tp.pitch_fine:.10f}", "PC_Switch": f"{float(p.pitch_switch):.10f}",
        "IPC_Vramp": f"{0.8 * op.wind_rated:.4f} {op.wind_rated:.4f}",
        "VS_GenEff": f"{100.0 * tp.gen_efficiency:.6f}", "VS_ArSatTq": f"{turbine.rated_torque / N:.8e}",
        "VS_MaxRat": f"{q_rate:.8e}", "VS_MaxTq": f"{float(p.torque_max) / N:.8e}",
        "VS_MinOMSpd": f"{op.min_rotor_speed * N:.8f}", "VS_Rgn2K": f"{turbine.k_opt_hss:.10e}",
        "VS_RtPwr": f"{op.rated_power:.8e}", "VS_RtTq": f"{turbine.rated_torque / N:.10e}", "VS_RefSpd": f"{w_g:.8f}",
        "VS_KP": f"{vs_kp:.8e}", "VS_KI": f"{vs_ki:.8e}", "VS_TSRopt": f"{turbine.tsr_opt:.6f}",
        "VS_FBP_U": f"{op.wind_rated:.4f}",
        "VS_FBP_Omega": f"{w_g:.6e}", "VS_FBP_Tau": f"{turbine.rated_torque / N:.6e}",
        "PRC_WindSpeeds": f"{op.wind_cut_in:.4f} {op.wind_cut_out:.4f}", "PRC_GenSpeeds": f"{w_g:.6e} {w_g:.6e}",
        "WE_BladeRadius": f"{tp.radius:.6f}", "WE_Gamma": f"{float(p.wse_gamma):.8e}", "WE_GearboxRatio": f"{N:.6f}",
        "WE_Jtot": f"{tp.J_t + tp.J_g:.8e}", "WE_RhoAir": f"{tp.rho:.6f}", "PerfFileName": f'"{perf_name}"',
        "PerfTableSize": f"{tab.pitch.size} {tab.tsr.size}",
        "WE_FOPoles_v": f"{op.wind_cut_in:.4f} {op.wind_cut_out:.4f}",
        "PS_BldPitchMin_N": str(ps_w.size), "PS_WindSpeeds": _arr(ps_w, "{:.6f}"),
        "PS_BldPitchMin": _arr(ps_b, "{:.8f}"),
        "SU_RotorSpeedThresh": f"{0.5 * op.rated_rotor_speed:.6f}",
        "SD_MaxGenSpd": f"{1.2 * w_g:.6f}", "SD_MaxTorqueRate": f"{q_rate:.6e}",
    }


def write_discon_in(turbine: Any, controller: Any, path: str | Path, *, vs_omega_n: float = 0.2,
                    vs_zeta: float = 0.7) -> DisconInExport:
    """Write ``controller`` (a :class:`~windcontrol.control.baseline.BaselineController` of ``turbine``) as a ROSCO
    2.10 DISCON.IN at ``path`` and the turbine's cp/ct table as ``Cp_Ct_Cq.<turbine>.txt`` beside it
    (``PerfFileName`` names it relative to the DISCON.IN, as ROSCO resolves it).

    Parameters
    ----------
    turbine : Turbine  with a tabulated cp model (ROSCO needs the table)
    controller : BaselineController
    path : str or Path  the DISCON.IN to write (its folder is created)
    vs_omega_n : float  natural frequency of ROSCO's region-2½ torque PI [rad/s]
    vs_zeta : float  its damping ratio [-]

    Returns
    -------
    DisconInExport

    Raises
    ------
    ConfigError
        The turbine has no cp table, or the folder cannot be written.
    """
    from windcontrol.models.aero import CpTable, write_rosco_cp

    tab = turbine.params.cp_model
    if not isinstance(tab, CpTable) or not tab.has_pitch:
        raise ConfigError(f"turbine: expected a tabulated cp(λ, β) model for ROSCO's PerfFileName, found "
                          f"{type(tab).__name__} in {turbine.name}")
    path = Path(path)
    perf = path.parent / f"Cp_Ct_Cq.{turbine.name}.txt"
    fields = _tuned_fields(turbine, controller, perf.name, vs_omega_n, vs_zeta)
    lines = [f"! Controller parameter input file for {turbine.name}",
             "!    - written by windcontrol from its baseline controller's tuning, in the ROSCO 2.10 layout", ""]
    for section, entries in _LAYOUT:
        lines.append(f"!------- {section} " + "-" * max(4, 70 - len(section)))
        for key, default, desc in entries:
            value = fields.get(key, default)
            if value == "":
                raise ConfigError(f"DISCON.IN field {key}: expected a value from windcontrol's tuning, found none")
            lines.append(f"{value:<19} ! {key:<17} - {desc}")
        lines.append("")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines))
        write_rosco_cp(tab, perf, wind=turbine.operation.wind_rated, title=turbine.name)
    except OSError as exc:
        raise ConfigError(f"--discon-out: expected a writable file, found {path} ({exc.strerror})") from None
    return DisconInExport(path, perf, {k: v.strip('"') for k, v in fields.items()})
