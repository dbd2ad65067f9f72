"""State and parameter estimation: Kalman filter and RTS smoother, EKF for any plant, RLS with variable
forgetting, wind-speed observers and the tower observer (SPEC §3).

Every estimator has the explicit-state shape ``init(params) -> state``,
``step(params, state, measurement, t) -> (state, output)`` so it runs inside ``lax.scan``, under ``vmap`` and
step by step.
"""

from windcontrol.estimation.ekf import (
    EKFOutput,
    EKFParams,
    EKFState,
    ekf_filter,
    ekf_filter_scan,
    ekf_from_plant,
    ekf_init,
    ekf_jacobians,
    ekf_params,
    ekf_step,
)
from windcontrol.estimation.kalman import (
    KalmanOutput,
    KalmanParams,
    KalmanRecord,
    KalmanState,
    SmoothedRecord,
    StationaryGain,
    check_finite_state,
    kalman_init,
    kalman_params,
    kalman_step,
    nees,
    nis,
    rts_smooth,
    stationary_gain,
)
from windcontrol.estimation.kalman import filter as kalman_filter
from windcontrol.estimation.kalman import filter_scan as kalman_filter_scan
from windcontrol.estimation.rls import (
    RecursiveLeastSquares,
    RLSOutput,
    RLSParams,
    RLSState,
    arx_regressors,
    rls_init,
    rls_params,
    rls_scan,
    rls_step,
)
from windcontrol.estimation.tower_observer import (
    TowerObserverOutput,
    TowerObserverParams,
    TowerObserverState,
    curvature_per_displacement,
    modal_tower_kf,
    tower_init,
    tower_step,
)
from windcontrol.estimation.wind_observer import (
    AeroTorqueParams,
    BottassoWindParams,
    BottassoWindState,
    NovakWindOutput,
    NovakWindParams,
    WindObserverOutput,
    bottasso_from_turbine,
    bottasso_init,
    bottasso_step,
    bottasso_wind_ekf,
    novak_init,
    novak_step,
    novak_wind_kf,
)

__all__ = [
    "EKFOutput", "EKFParams", "EKFState", "ekf_filter", "ekf_filter_scan", "ekf_from_plant", "ekf_init",
    "ekf_jacobians", "ekf_params", "ekf_step",
    "KalmanOutput", "KalmanParams", "KalmanRecord", "KalmanState", "SmoothedRecord", "StationaryGain",
    "check_finite_state", "kalman_filter", "kalman_filter_scan", "kalman_init", "kalman_params", "kalman_step",
    "nees", "nis", "rts_smooth", "stationary_gain",
    "RecursiveLeastSquares", "RLSOutput", "RLSParams", "RLSState", "arx_regressors", "rls_init", "rls_params",
    "rls_scan", "rls_step",
    "TowerObserverOutput", "TowerObserverParams", "TowerObserverState", "curvature_per_displacement",
    "tower_init", "modal_tower_kf", "tower_step",
    "AeroTorqueParams", "BottassoWindParams", "BottassoWindState", "NovakWindOutput", "NovakWindParams",
    "WindObserverOutput", "bottasso_from_turbine", "bottasso_init", "bottasso_step", "bottasso_wind_ekf",
    "novak_init", "novak_step", "novak_wind_kf",
]
