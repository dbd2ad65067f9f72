"""LPV state feedback by LMIs: stabilisation of an open-loop-unstable affine system, ℓ2 bound, infeasibility."""

from __future__ import annotations

import numpy as np
import pytest

from windcontrol.control import lpv
from windcontrol.errors import DesignError

DT = 0.1
LMI_TOL = 1e-7  # Clarabel's default feasibility tolerance is 1e-8; allow for the scale of the LMIs


def unstable_affine(performance: bool = False, dt: float | None = DT) -> lpv.AffineLPV:
    """x1' = x2, x2' = ρ x1 + 0.1 x2 + u, ρ ∈ [0.5, 2] (a stiffness-like parameter, e.g. 1/m): unstable for
    every ρ. Discrete: forward Euler with dt."""
    if dt is None:
        A0, A1, B = np.array([[0.0, 1.0], [0.0, 0.1]]), np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0], [1.0]])
    else:
        A0 = np.array([[1.0, dt], [0.0, 1.0 + 0.1 * dt]])
        A1 = np.array([[0.0, 0.0], [dt, 0.0]])
        B = np.array([[0.0], [dt]])
    kw = {}
    if performance:
        kw = dict(Br=B.copy(), Cz=np.array([[1.0, 0.0], [0.0, 0.0]]), Dz=np.array([[0.0], [0.1]]))
    return lpv.AffineLPV([A0, A1], B, [0.5], [2.0], dt, **kw)


def hinf_frozen(sys: lpv.AffineLPV, cert: lpv.LPVCertificate, rho: float) -> float:
    A, B, Br = sys.at(rho)
    Acl = A - B @ cert.gain(rho)
    Ccl = sys.Cz - sys.Dz @ cert.gain(rho)
    w = np.linspace(0, np.pi / DT, 4000)
    z = np.exp(1j * w * DT)
    return max(np.linalg.svd(Ccl @ np.linalg.solve(zi * np.eye(2) - Acl, Br) + sys.Dzr, compute_uv=False)[0]
               for zi in z)


def test_open_loop_unstable_everywhere():
    sys = unstable_affine()
    for rho in np.linspace(0.5, 2.0, 7):
        assert np.abs(np.linalg.eigvals(sys.at(rho)[0])).max() > 1.0


@pytest.mark.parametrize("parameter_dependent", [True, False])
def test_discrete_lpv_stabilises_on_dense_grid(parameter_dependent):
    sys = unstable_affine()
    cert = lpv.synthesize(sys, parameter_dependent=parameter_dependent)
    assert cert.status == "optimal" and cert.vertices.shape == (2, 1)
    assert np.all(np.linalg.eigvalsh(cert.P) > 0)
    chk = lpv.check(sys, cert, n_grid=500)
    assert chk.rho.shape == (500, 1)
    assert chk.worst < 1.0 and chk.stable
    assert np.all(chk.lyapunov < 0)
    assert np.all(chk.lmi_min_eig > -LMI_TOL)
    assert np.allclose(chk.lmi_min_eig, cert.lmi_min_eig)
    if not parameter_dependent:
        assert np.allclose(cert.Ki[0], 0.0)


def test_l2_bound_is_minimised_and_holds_at_frozen_parameters():
    sys = unstable_affine(performance=True)
    cert = lpv.synthesize(sys)
    assert cert.gamma is not None and 0 < cert.gamma < 100
    chk = lpv.check(sys, cert, n_grid=500)
    assert chk.stable and np.all(chk.lmi_min_eig > -LMI_TOL)
    for rho in (0.5, 1.1, 2.0):
        assert hinf_frozen(sys, cert, rho) <= cert.gamma * (1 + 1e-6)
    # a fixed, feasible bound is certified; an impossible one raises DesignError saying so
    cert2 = lpv.synthesize(sys, gamma=2.0 * cert.gamma)
    assert cert2.gamma == pytest.approx(2.0 * cert.gamma)
    with pytest.raises(DesignError, match="LPV synthesis infeasible"):
        lpv.synthesize(sys, gamma=0.2 * cert.gamma)


def test_continuous_lpv_with_decay_rate():
    sys = unstable_affine(dt=None)
    cert = lpv.synthesize(sys, alpha=0.5)
    chk = lpv.check(sys, cert, n_grid=500)
    assert chk.worst < -0.5 + 1e-6 and chk.stable
    assert np.all(chk.lmi_min_eig > -LMI_TOL)


def test_two_parameters_use_four_vertices():
    A0 = np.array([[1.0, DT], [0.0, 1.0]])
    A1 = np.array([[0.0, 0.0], [DT, 0.0]])
    A2 = np.array([[0.0, 0.0], [0.0, 0.05]])
    sys = lpv.AffineLPV([A0, A1, A2], np.array([[0.0], [DT]]), [0.0, 0.0], [1.0, 1.0], DT)
    cert = lpv.synthesize(sys)
    assert cert.vertices.shape == (4, 2) and len(cert.Ki) == 2
    chk = lpv.check(sys, cert, n_grid=400)
    assert chk.rho.shape[0] == 400 and chk.stable


def test_infeasible_and_bad_input_raise():
    sys = lpv.AffineLPV([np.array([[1.2, 0.0], [0.0, 0.5]]), np.zeros((2, 2))], np.array([[0.0], [1.0]]),
                        [0.0], [1.0], DT)  # the unstable mode is not reachable from u
    with pytest.raises(DesignError, match="LPV synthesis infeasible"):
        lpv.synthesize(sys)
    with pytest.raises(DesignError, match="B: depends on rho"):
        lpv.synthesize(lpv.AffineLPV([np.eye(2), np.zeros((2, 2))], [np.ones((2, 1)), np.ones((2, 1))], [0.0],
                                     [1.0], DT))
    with pytest.raises(DesignError, match="rho_min, rho_max: expected finite 1-D bounds"):
        lpv.AffineLPV([np.eye(2), np.eye(2)], np.ones((2, 1)), [1.0], [0.0], DT)
    with pytest.raises(DesignError, match=r"A: expected a matrix or a sequence of 2 matrices"):
        lpv.AffineLPV([np.eye(2)], np.ones((2, 1)), [0.0], [1.0], DT)
    with pytest.raises(DesignError, match=r"B: expected shape \(2, \*\)"):
        lpv.AffineLPV([np.eye(2), np.eye(2)], np.ones((3, 1)), [0.0], [1.0], DT)
    with pytest.raises(DesignError, match="Br, Cz: expected both"):
        lpv.AffineLPV([np.eye(2), np.eye(2)], np.ones((2, 1)), [0.0], [1.0], DT, Br=np.ones((2, 1)))
    with pytest.raises(DesignError, match="gamma: given, but the system has no performance channel"):
        lpv.synthesize(unstable_affine(), gamma=1.0)


def badly_scaled(T: np.ndarray) -> lpv.AffineLPV:
    """The performance system of :func:`unstable_affine` in the coordinates x_b = T x (e.g. a state in Pa next
    to one in rad)."""
    s = unstable_affine(performance=True)
    Ti = np.linalg.inv(T)
    return lpv.AffineLPV([T @ M @ Ti for M in s.A], [T @ M for M in s.B], s.rho_min, s.rho_max, s.dt,
                         Br=[T @ M for M in s.Br], Cz=s.Cz @ Ti, Dz=s.Dz)


def test_scaling_recovers_the_design_of_a_badly_scaled_system():
    """States in units 1e5 and 1e-3 apart: solved as posed, Clarabel fails (the failure mode of the crane LPV
    with a pressure penalty); with the state magnitudes as ``scaling`` the solver sees the well-scaled data, so
    γ and the closed loop equal those of the design on the original coordinates (rel. 1e-6: the two solves get
    data equal up to rounding), and the mapped-back K, P are those of x_b = T x."""
    T = np.diag([1e5, 1e-3])
    b = badly_scaled(T)
    with pytest.raises(DesignError, match="LPV synthesis"):
        lpv.synthesize(b)
    ref = lpv.synthesize(unstable_affine(performance=True))
    cert = lpv.synthesize(b, scaling=np.diag(T))
    assert cert.status == "optimal" and np.allclose(cert.scaling, np.diag(T))
    assert cert.gamma == pytest.approx(ref.gamma, rel=1e-6)
    for rho in (0.5, 1.3, 2.0):
        assert np.allclose(cert.gain(rho) @ T, ref.gain(rho), rtol=1e-5, atol=1e-8)
        A, B, _ = b.at(rho)
        Ar, Bb, _ = unstable_affine(performance=True).at(rho)
        ev = np.sort_complex(np.linalg.eigvals(A - B @ cert.gain(rho)))
        ev_ref = np.sort_complex(np.linalg.eigvals(Ar - Bb @ ref.gain(rho)))
        assert np.allclose(ev, ev_ref, rtol=1e-5, atol=1e-8)
    assert np.allclose(T @ cert.P @ T, ref.P, rtol=1e-5)
    chk = lpv.check(b, cert, n_grid=500)
    assert chk.stable and np.allclose(chk.lmi_min_eig, cert.lmi_min_eig) and np.all(chk.lmi_min_eig > -LMI_TOL)


def test_auto_scaling_solves_and_certifies():
    """``scaling="auto"`` (Cz column norms, balancing for the state z does not see) solves the badly scaled
    system; its bound holds at frozen parameters (the trace normalisation of Q is then applied in the scaled
    coordinates, so γ need not equal the unscaled optimum, but it is a valid bound); bad scalings raise."""
    b = badly_scaled(np.diag([1e5, 1e-3]))
    cert = lpv.synthesize(b, scaling="auto")
    chk = lpv.check(b, cert, n_grid=500)
    assert chk.stable and np.all(chk.lmi_min_eig > -LMI_TOL)
    for rho in (0.5, 1.1, 2.0):
        assert hinf_frozen(b, cert, rho) <= cert.gamma * (1 + 1e-6)
    # unscaled system: a unit scaling is the unscaled design
    s = unstable_affine(performance=True)
    assert np.allclose(lpv.synthesize(s, scaling=[1.0, 1.0]).K0, lpv.synthesize(s).K0, rtol=1e-9)
    for bad in ("balanced", [1.0], [1.0, -2.0], [1.0, np.nan]):
        with pytest.raises(DesignError, match="scaling: expected None, 'auto' or 2 positive state magnitudes"):
            lpv.synthesize(s, scaling=bad)
