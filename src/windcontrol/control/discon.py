"""Bladed-style ``DISCON`` controllers (ROSCO's ``libdiscon.so``, DTU's, vendors') in windcontrol's loop via ``ctypes``.

The external-controller interface of GH Bladed (the "legacy" DLL interface, Bladed User Manual appendix A; the one
OpenFAST's ServoDyn implements) is one C-callable routine::

    void DISCON(float *avrSWAP, int *aviFAIL, const char *accINFILE, char *avcOUTNAME, char *avcMSG);

``avrSWAP`` is a single-precision "swap" array: the simulator writes the measurements into fixed records and reads
the demands back from others (1-based record numbers, as in the manual):

====  ===  ============================================================================
 rec  dir  meaning
====  ===  ============================================================================
 1    in   status: 0 first call, 1 every later call, -1 the last call
 2    in   current time [s]
 3    in   communication interval [s]
 4    in   blade 1 pitch angle [rad] (33, 34: blades 2 and 3)
 5    in   below-rated pitch set point [rad];  6, 7: minimum / maximum pitch [rad]
 8,9  in   minimum / maximum pitch rate [rad/s]
 10   in   pitch actuator type: 0 = position (the only one used here)
 13   in   demanded power [W];  14: measured shaft power [W];  15: measured electrical power [W]
 16   in   optimal-mode gain [N m s²/rad²] (generator side); 17, 18: min / max generator speed [rad/s]
 19   in   rated generator speed [rad/s];  22: rated generator torque [N m]
 20   in   measured generator speed (high-speed side) [rad/s];  21: measured rotor speed [rad/s]
 23   in   measured generator torque (high-speed side) [N m]
 24   in   measured yaw error [rad] (0 here)
 27   in   hub-height wind speed [m/s]
 28   in   pitch control: 0 collective, 1 individual
 37   in   nacelle yaw angle from north [rad] (0 here)
 42   out  demanded pitch blade 1 [rad] (43, 44: blades 2, 3; 45: collective)
 47   out  demanded generator torque (high-speed side) [N m]
 48   out  demanded nacelle yaw rate [rad/s] (ignored: no yaw in the plant)
 49   in   size of the message buffer [chars]; 50: characters in accINFILE; 51: in avcOUTNAME
 53   in   tower-top fore-aft acceleration [m/s²]
 60   in   rotor azimuth [rad]
 61   in   number of blades
 129  in   size of the swap array
====  ===  ============================================================================

ROSCO's extended interface (``Ext_Interface = 1`` in its DISCON.IN) additionally reads platform motions from records
1001 onwards; the swap array is therefore allocated with ``swap_size`` (default 4000) records, the platform records
left at zero (the plant is fixed-bottom).

A Fortran library keeps its module (``SAVE``) variables once per *loaded copy*, and ROSCO refuses a second status-0
call on the same copy. Each :meth:`DisconController.init` therefore copies the library file to a fresh temporary
folder and loads that copy, so two controllers in one process share no state and one controller can be run again.
The DISCON.IN is copied beside it with its relative file names (``PerfFileName``, ``OL_Filename``) made absolute
(ROSCO resolves them against the folder of the file it is given) and, unless ``debug_dir`` is given, with
``LoggingLevel = 0`` (ROSCO's debug files cost about 1 ms per call). What the library prints on its first and last
call (ROSCO's banner and warnings) is captured from the process's standard output and kept in
``session.messages`` and the log, never printed.

The controller is plain Python (a ``ctypes`` call per sample): it runs in the stepping driver
(:func:`~windcontrol.sim.simulate_stepping`, :class:`~windcontrol.sim.Stepper`); ``simulate``/``simulate_batch``
(which trace the controller with JAX) refuse it. ``simulate_stepping`` calls :meth:`DisconController.finish`
(status -1) when the run ends.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, DeviceError, SimulationError

__all__ = ["DisconController", "DisconSession", "discon_from_spec", "rosco_discon_in", "rosco_library", "steady_start"]

_log = logging.getLogger(__name__)

# 0-based indices into avrSWAP (record number − 1)
_STATUS, _TIME, _DT, _PITCH1 = 0, 1, 2, 3
_PITCH_SET, _PITCH_MIN, _PITCH_MAX, _RATE_MIN, _RATE_MAX, _ACT_TYPE = 4, 5, 6, 7, 8, 9
_PITCH_DEM_PREV = 10
_POWER_DEM, _POWER_SHAFT, _POWER_EL, _K_OPT, _GEN_MIN, _GEN_MAX, _GEN_RATED = 12, 13, 14, 15, 16, 17, 18
_GEN_SPEED, _ROTOR_SPEED, _TORQUE_RATED, _GEN_TORQUE, _YAW_ERR, _WIND = 19, 20, 21, 22, 23, 26
_PITCH_MODE, _PITCH2, _PITCH3, _YAW_NORTH = 27, 32, 33, 36
_PITCH_DEM1, _PITCH_DEM2, _PITCH_DEM3, _PITCH_DEM_COLL, _TORQUE_DEM = 41, 42, 43, 44, 46
_MSG_SIZE, _INFILE_SIZE, _OUTNAME_SIZE, _FA_ACC, _AZIMUTH, _N_BLADES, _SWAP_SIZE = 48, 49, 50, 52, 59, 60, 128

# environment: gfortran's preconnected units (stdout) unbuffered, so what the library prints during a call can be
# captured by redirecting the file descriptor for that call (set before the first library is loaded)
os.environ.setdefault("GFORTRAN_UNBUFFERED_PRECONNECTED", "y")

_LOADED_ORIGINALS: dict[str, ctypes.CDLL] = {}

_FLOAT_P = ctypes.POINTER(ctypes.c_float)
_F64 = np.dtype(np.float64)
_TWO_PI = 2.0 * math.pi


def _load_original(path: Path) -> ctypes.CDLL:
    """Load the library at its own path once per process (so its dependencies resolve through its own run path;
    the per-instance copies then find them already loaded). Its state is never used."""
    key = str(path)
    if key not in _LOADED_ORIGINALS:
        try:
            lib = ctypes.CDLL(key)
        except OSError as exc:
            raise ConfigError(f"library: expected a shared library for this machine ({sys.platform}, "
                              f"{ctypes.sizeof(ctypes.c_void_p) * 8}-bit), found {path} that cannot be loaded: "
                              f"{exc}") from None
        if not hasattr(lib, "DISCON"):
            raise ConfigError(f"library: expected a Bladed-style controller exporting 'DISCON', found {path} "
                              "without that symbol")
        _LOADED_ORIGINALS[key] = lib
    return _LOADED_ORIGINALS[key]


_PATH_KEYS = ("PerfFileName", "OL_Filename", "DLL_FileName", "DLL_InFile")


def _prepare_infile(infile: Path, folder: Path, keep_logging: bool) -> Path:
    """Copy ``infile`` into ``folder`` with relative file names made absolute (and ``LoggingLevel`` 0 unless
    ``keep_logging``)."""
    lines = infile.read_text(encoding="utf-8", errors="replace").splitlines()
    out = []
    for line in lines:
        code, _, comment = line.partition("!")
        key = comment.split()[0] if comment.split() else ""
        if key in _PATH_KEYS:
            m = re.match(r'\s*"([^"]*)"', code)
            if m and m.group(1) and m.group(1) != "unused" and not os.path.isabs(m.group(1)):
                cand = (infile.parent / m.group(1)).resolve()
                if cand.exists():
                    line = f'"{cand}"' + code[m.end():] + "!" + comment
        elif key == "LoggingLevel" and not keep_logging:
            line = "0                   !" + comment
        out.append(line)
    dst = folder / infile.name
    dst.write_text("\n".join(out) + "\n", encoding="utf-8")
    return dst


class _CaptureStdout:
    """Redirect the process's standard output (file descriptor 1) into a file for the duration of a call."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __enter__(self) -> _CaptureStdout:
        sys.stdout.flush()
        self._saved = os.dup(1)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        os.dup2(self._fd, 1)
        return self

    def __exit__(self, *exc: object) -> None:
        os.dup2(self._saved, 1)
        os.close(self._saved)
        os.close(self._fd)


@dataclass(eq=False)
class DisconSession:
    """One loaded copy of a DISCON library and its swap array (the controller "state"; mutable, owned by one run).

    Attributes
    ----------
    folder : Path  temporary folder with the library copy and the prepared DISCON.IN
    swap : ndarray of float32  the swap array
    k : int  controller steps taken
    messages : list of str  what the library printed on its first and last calls
    finished : bool  the status -1 call was made (the copy is unloaded)
    failed : bool  a call reported aviFAIL < 0 (then no status -1 call is made)
    """

    folder: Path
    lib: Any
    fn: Any
    swap: np.ndarray
    fail: ctypes.c_int
    infile: bytes
    outname: bytes
    msg: Any
    k: int = 0
    azimuth: float = 0.0
    tower_v: float = 0.0
    messages: list[str] = field(default_factory=list)
    finished: bool = False
    failed: bool = False
    ratio: float = 1.0          # gearbox ratio [-] (the swap array is on the generator side)
    ptr: Any = None             # the swap array and aviFAIL as ctypes arguments (made once: they cost µs per call)
    fail_p: Any = None

    def __post_init__(self) -> None:
        self.ptr = self.swap.ctypes.data_as(_FLOAT_P)
        self.fail_p = ctypes.byref(self.fail)

    def call(self, status: int, capture: bool) -> None:
        """One DISCON call with ``status``; raises DeviceError when aviFAIL < 0."""
        self.swap[_STATUS] = status
        fail = self.fail
        fail.value = 0
        ptr = self.ptr
        if capture:
            log = self.folder / "stdout.txt"
            with _CaptureStdout(log):
                self.fn(ptr, self.fail_p, self.infile, self.outname, self.msg)
                _flush_fortran(self.lib)
            text = log.read_text(errors="replace").strip()
            log.unlink()
            if text:
                self.messages.append(text)
                _log.debug("DISCON printed: %s", text)
        else:
            self.fn(ptr, self.fail_p, self.infile, self.outname, self.msg)
        if fail.value < 0:
            self.failed = True
            text = " ".join(self.msg.value.decode(errors="replace").split())
            text = text.replace(str(self.folder) + os.sep, "")
            raise DeviceError(f"DISCON reported an error (aviFAIL = {self.fail.value}) at t = "
                              f"{float(self.swap[_TIME]):.6g} s: {text or '(no message)'}")
        if self.fail.value > 0:
            text = self.msg.value.decode(errors="replace").strip()
            if text:
                _log.info("DISCON message: %s", text)

    def close(self) -> None:
        """Unload the copy and delete the folder (idempotent)."""
        if self.lib is not None:
            handle = self.lib._handle
            self.lib = self.fn = None
            _dlclose(handle)
        shutil.rmtree(self.folder, ignore_errors=True)


def _flush_fortran(lib: Any) -> None:
    """Flush gfortran's standard-output unit (6) of the runtime ``lib`` uses, so what it printed lands in the
    capture (its buffering depends on which copy of the runtime loaded first); no-op for other runtimes."""
    flush = getattr(lib, "_gfortran_flush_i4", None)
    if flush is not None:
        flush.argtypes = [ctypes.POINTER(ctypes.c_int)]
        flush(ctypes.byref(ctypes.c_int(6)))


def _dlclose(handle: int) -> None:
    try:
        import _ctypes

        _ctypes.dlclose(handle)
    except (ImportError, AttributeError, OSError) as exc:  # the mapping then stays until the process ends
        _log.debug("dlclose failed: %s", exc)


@dataclass(frozen=True, eq=False)
class DisconController:
    """A Bladed-style DISCON library as a windcontrol controller (see the module docstring).

    Parameters
    ----------
    library : str or Path
        The compiled controller (``libdiscon.so``).
    infile : str or Path
        Its parameter file (ROSCO: ``DISCON.IN``).
    turbine : Turbine
        The turbine: gearbox ratio (the swap array is on the generator side), generator efficiency, pitch and speed
        limits reported to the library, number of blades.
    dt : float
        Communication interval [s] (the controller sample time; ROSCO tunes its filters for the DISCON.IN's own).
    debug_dir : str or Path, optional
        Keep the library's own debug output (ROSCO's ``LoggingLevel``) and write it there (root name
        ``windcontrol``); default: ``LoggingLevel = 0``.
    swap_size : int
        Records of the swap array [-] (≥ 1018 for ROSCO's extended interface).
    msg_size : int
        Size of the message buffer [chars].

    Measurements: ``omega_g`` (low-speed side) [rad/s], ``omega_r`` [rad/s], ``pitch`` [rad], ``torque_gen`` [N m]
    (low-speed side), ``power`` [W], ``wind`` (hub height) [m/s], ``tower_v`` [m/s] (its difference quotient is the
    fore-aft acceleration). Commands: ``torque_gen_cmd`` [N m] (low-speed side), ``pitch_cmd`` [rad].

    Raises
    ------
    ConfigError
        A missing file, a file that is not a loadable library for this machine, a library without ``DISCON``, an
        invalid ``dt`` or sizes.
    """

    library: Path
    infile: Path
    turbine: Any
    dt: float
    debug_dir: Path | None = None
    swap_size: int = 4000
    msg_size: int = 1024
    measurement_names: tuple[str, ...] = ("omega_g", "omega_r", "pitch", "torque_gen", "power", "wind", "tower_v")
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")
    params: Any = None
    stepping_only: bool = True

    def __post_init__(self) -> None:
        lib, inf = Path(self.library), Path(self.infile)
        if not lib.is_file():
            raise ConfigError(f"library: expected a DISCON shared library file, found no file at {lib}")
        if not inf.is_file():
            raise ConfigError(f"infile: expected the controller's parameter file (DISCON.IN), found no file at {inf}")
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"dt: expected a positive communication interval [s], found {self.dt!r}")
        if not (isinstance(self.swap_size, int) and self.swap_size >= 1100):
            raise ConfigError(f"swap_size: expected an integer >= 1100 records, found {self.swap_size!r}")
        if not (isinstance(self.msg_size, int) and self.msg_size >= 64):
            raise ConfigError(f"msg_size: expected an integer >= 64 chars, found {self.msg_size!r}")
        object.__setattr__(self, "library", lib.resolve())
        object.__setattr__(self, "infile", inf.resolve())
        object.__setattr__(self, "dt", float(self.dt))
        if self.debug_dir is not None:
            object.__setattr__(self, "debug_dir", Path(self.debug_dir).resolve())
        _load_original(self.library)

    @property
    def description(self) -> str:
        return f"DISCON {self.library.name} with {self.infile.name} (dt = {self.dt:g} s) for {self.turbine.name}"

    # -- protocol ----------------------------------------------------------------------------------------
    def init(self, params: Any = None) -> DisconSession:
        """Load a fresh copy of the library (new temporary folder); the status-0 call happens on the first step."""
        folder = Path(tempfile.mkdtemp(prefix="windcontrol-discon-"))
        try:
            copy = folder / self.library.name
            shutil.copy2(self.library, copy)
            lib = ctypes.CDLL(str(copy))
            fn = lib.DISCON
            fn.argtypes = [_FLOAT_P, ctypes.POINTER(ctypes.c_int), ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p]
            fn.restype = None
            inf = _prepare_infile(self.infile, folder, keep_logging=self.debug_dir is not None)
        except (OSError, AttributeError) as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise ConfigError(f"library: expected a loadable copy of {self.library}, found: {exc}") from None
        if self.debug_dir is not None:
            self.debug_dir.mkdir(parents=True, exist_ok=True)
            root = self.debug_dir / "windcontrol"
        else:
            root = folder / "windcontrol"
        infile_b = str(inf).encode() + b"\0"
        out_b = str(root).encode() + b"\0"
        s = DisconSession(folder, lib, fn, np.zeros(self.swap_size, np.float32), ctypes.c_int(0), infile_b, out_b,
                          ctypes.create_string_buffer(self.msg_size), ratio=float(self.turbine.gearbox_ratio))
        self._fill_constants(s.swap, len(infile_b), len(out_b))
        return s

    def _fill_constants(self, sw: np.ndarray, n_in: int, n_out: int) -> None:
        t = self.turbine
        p, op = t.params, t.operation
        N = t.gearbox_ratio
        sw[_DT] = self.dt
        sw[_PITCH_SET] = p.pitch_fine
        sw[_PITCH_MIN], sw[_PITCH_MAX] = p.pitch_min, p.pitch_max
        sw[_RATE_MIN], sw[_RATE_MAX] = -p.pitch_rate_max, p.pitch_rate_max
        sw[_ACT_TYPE] = 0.0
        sw[_POWER_DEM] = op.rated_power
        sw[_K_OPT] = t.k_opt_hss
        sw[_GEN_MIN] = op.min_rotor_speed * N
        sw[_GEN_MAX] = sw[_GEN_RATED] = op.rated_rotor_speed * N
        sw[_TORQUE_RATED] = t.rated_torque / N
        sw[_PITCH_MODE] = 0.0
        sw[_MSG_SIZE], sw[_INFILE_SIZE], sw[_OUTNAME_SIZE] = self.msg_size, n_in, n_out
        sw[_N_BLADES] = t.spec.rotor.n_blades
        sw[_SWAP_SIZE] = self.swap_size

    def step(self, params: Any, state: DisconSession, measurement: Any, t: Any) -> tuple[DisconSession, np.ndarray]:
        """One DISCON call (status 0 on the first); returns the session and [torque_gen_cmd [N m], pitch_cmd [rad]].

        Raises
        ------
        ConfigError
            Called under JAX tracing (``simulate``/``simulate_batch``): use the stepping driver.
        DeviceError
            The library set aviFAIL < 0 (its message is in the text).
        SimulationError
            The library returned a non-finite demand (names the step and time).
        """
        if not isinstance(state, DisconSession):
            raise ConfigError("DisconController: expected the stepping driver (simulate_stepping / Stepper), found "
                              f"a traced call with state {type(state).__name__}")
        if state.finished:
            raise ConfigError("DisconController: expected a running session, found one already finished "
                              "(call init again)")
        s, sw, dt, k = state, state.swap, self.dt, state.k
        if not (type(measurement) is np.ndarray and measurement.dtype == _F64):
            measurement = np.asarray(measurement, dtype=float)
        w_g, w_r, beta, q_g, power, wind, tower_v = measurement[:7].tolist()
        N = s.ratio
        tf = float(t)
        if k > 0:
            s.azimuth = (s.azimuth + w_r * dt) % _TWO_PI
        sw[_TIME] = tf
        sw[_PITCH1] = sw[_PITCH2] = sw[_PITCH3] = beta
        sw[_POWER_SHAFT] = q_g * w_g
        sw[_POWER_EL] = power
        sw[_GEN_SPEED] = w_g * N
        sw[_ROTOR_SPEED] = w_r
        sw[_GEN_TORQUE] = q_g / N
        sw[_WIND] = wind
        sw[_FA_ACC] = 0.0 if k == 0 else (tower_v - s.tower_v) / dt
        sw[_AZIMUTH] = s.azimuth
        s.tower_v = tower_v
        s.call(0 if k == 0 else 1, capture=k == 0)
        n_bl = min(max(int(sw[_N_BLADES]), 1), 3)
        pitch = sum(sw[_PITCH_DEM1:_PITCH_DEM1 + n_bl].tolist()) / n_bl   # mean of the blades' demands (float64)
        torque = float(sw[_TORQUE_DEM]) * N
        if not (math.isfinite(pitch) and math.isfinite(torque)):
            s.k += 1
            raise SimulationError(f"DISCON returned a non-finite demand at controller step {s.k - 1} (t = {tf:.6g} s): "
                                  f"generator torque {torque!r} N m, pitch {pitch!r} rad", time=tf)
        sw[_PITCH_DEM_PREV] = pitch
        s.k += 1
        return s, np.array([torque, pitch])

    def finish(self, params: Any, state: DisconSession) -> None:
        """The last call (status -1), then unload the copy and delete its folder (idempotent)."""
        if not isinstance(state, DisconSession) or state.finished:
            return
        try:
            if state.k > 0 and state.lib is not None and not state.failed:
                state.call(-1, capture=True)
        finally:
            state.finished = True
            state.close()

    def initial_plant_state(self, plant: Any, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """A start of ``plant`` near the steady state at ``wind`` [m/s] (see :func:`steady_start`)."""
        return steady_start(self.turbine, plant, wind)


def steady_start(turbine: Any, plant: Any, wind: float) -> tuple[np.ndarray, np.ndarray]:
    """Initial state and inputs of ``plant`` for a controller whose operating point is not known in advance (a
    DISCON library): rotor speed λ_opt v/R clipped to [ω_min, ω_rated]; above rated (the fine-pitch aerodynamic
    torque at rated speed exceeds the rated torque) the pitch that balances the rated torque at rated speed
    (bisection), else fine pitch with the generator torque equal to the aerodynamic torque (a torque balance, so
    the run starts without a speed transient); shaft twist and tower deflection at their static values.

    Parameters
    ----------
    turbine : Turbine;  plant : Plant (``turbine.plant("full")`` or another with these state names)
    wind : float  hub-height wind at t = 0 [m/s]

    Returns
    -------
    (x0, u0) : ndarray, ndarray  [SI] in ``plant.state_names`` / ``plant.input_names`` order
    """
    from windcontrol.models import aero

    tp, op = turbine.params, turbine.operation
    v = max(float(wind), 0.1)
    R, rho, model = tp.radius, tp.rho, tp.cp_model

    def qa(w: float, b: float) -> float:
        return float(aero.torque_aero(model, w, v, b, R, rho))

    w = min(max(turbine.tsr_opt * v / R, op.min_rotor_speed), op.rated_rotor_speed)
    beta, q = tp.pitch_fine, qa(w, tp.pitch_fine)
    q_r = turbine.rated_torque
    if w >= op.rated_rotor_speed and qa(w, tp.pitch_fine) > q_r:
        lo, hi = tp.pitch_fine, min(tp.pitch_max, math.radians(45.0))
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if qa(w, mid) > q_r else (lo, mid)
        beta, q = 0.5 * (lo + hi), q_r
    th = 0.0
    if model.has_ct and turbine.spec.tower is not None:
        th = float(aero.thrust(model, w, v, beta, R, rho)) / tp.tower_stiffness
    values = {"omega_r": w, "omega_g": w, "theta_s": q / tp.K_s, "pitch": beta, "pitch_rate": 0.0,
              "torque_gen": q, "tower_x": th, "tower_v": 0.0, "torque_gen_cmd": q, "pitch_cmd": beta}
    x0 = np.array([values.get(n, 0.0) for n in plant.state_names], float)
    u0 = np.array([values.get(n, 0.0) for n in plant.input_names], float)
    return x0, u0


def _site_packages() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("rosco")
    if spec is None or not spec.submodule_search_locations:
        raise ConfigError("rosco: expected the 'rosco' package installed (pip install --no-deps rosco==2.10.6), "
                          "found it missing")
    return Path(list(spec.submodule_search_locations)[0]).parent


def rosco_library() -> Path:
    """Path of ROSCO's compiled ``libdiscon`` in the installed ``rosco`` package (its toolbox is not imported).

    Raises
    ------
    ConfigError
        ``rosco`` not installed or without the library.
    """
    root = _site_packages() / "rosco" / "lib"
    for name in ("libdiscon.so", "libdiscon.dylib", "libdiscon.dll"):
        if (root / name).is_file():
            return root / name
    raise ConfigError(f"rosco: expected the compiled controller libdiscon.* in {root}, found none")


_ROSCO_CASES = {"nrel5mw": ("NREL-5MW", "DISCON.IN"),
                "iea15mw": ("IEA-15-240-RWT/IEA-15-240-RWT-Monopile", "IEA-15-240-RWT-Monopile_DISCON.IN")}


def rosco_discon_in(turbine_name: str) -> Path:
    """ROSCO's own DISCON.IN for a shipped turbine (``nrel5mw``, ``iea15mw``) from the installed test cases.

    Raises
    ------
    ConfigError
        Unknown turbine, or the file is missing.
    """
    if turbine_name not in _ROSCO_CASES:
        raise ConfigError(f"turbine: expected one of {sorted(_ROSCO_CASES)} for ROSCO's DISCON.IN, found "
                          f"{turbine_name!r}")
    folder, name = _ROSCO_CASES[turbine_name]
    path = _site_packages() / "Examples" / "Test_Cases" / folder / name
    if not path.is_file():
        raise ConfigError(f"rosco: expected ROSCO's DISCON.IN for {turbine_name} at {path}, found no file")
    return path


def discon_from_spec(spec: str, discon_in: str | Path | None, turbine: Any, dt: float) -> DisconController:
    """The controller a command-line ``--controller`` names: ``rosco`` (ROSCO's installed library; its DISCON.IN
    for the turbine unless ``discon_in`` is given) or ``discon:PATH`` (a library; ``discon_in`` required).

    Raises
    ------
    ConfigError
        Another spec, a missing ``--discon-in``, or the errors of :class:`DisconController`.
    """
    if spec == "rosco":
        infile = Path(discon_in) if discon_in is not None else rosco_discon_in(turbine.name)
        return DisconController(rosco_library(), infile, turbine=turbine, dt=dt)
    if spec.startswith("discon:") and len(spec) > len("discon:"):
        if discon_in is None:
            raise ConfigError(f"--discon-in: expected the parameter file of {spec[7:]!r}, found none")
        return DisconController(Path(spec[7:]), Path(discon_in), turbine=turbine, dt=dt)
    raise ConfigError(f"--controller: expected 'baseline', 'rosco' or 'discon:PATH', found {spec!r}")
