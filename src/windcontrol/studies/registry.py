"""The one registry of the end-to-end studies (``windcontrol study NAME``, ``windcontrol study --list``).

Each study is named here once, with its settings class (which has ``quick(seed)``), the factory of its default
settings and its ``run(settings, out, progress=...)``. The study modules are heavy to import (JAX, the models they
build), so an entry names them by module path and imports them on first use: listing the studies imports none.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from windcontrol.errors import ConfigError

__all__ = ["Study", "StudyResult", "STUDIES", "study", "study_names"]


@dataclass(frozen=True)
class StudyResult:
    """The outcome of any study, the same for all (:meth:`Study.run`).

    Attributes
    ----------
    name : str
        The study's registry name.
    report_path : Path or None
        Its HTML report (the study result's ``report_path``).
    findings : list of dict
        The ``findings`` of its ``results.json`` (``{claim, source, quantity, value, criterion, holds}``, see
        :mod:`windcontrol.studies.findings`), else those of its result object, else empty.
    files : tuple of Path
        The files the run wrote or rewrote under ``out``, sorted.
    result : object
        The study's own result (its module's result class, with every number of every stage).
    """

    name: str
    report_path: Path | None
    findings: list[dict[str, Any]] = field(default_factory=list)
    files: tuple[Path, ...] = ()
    result: Any = None


def _snapshot(out: Path) -> dict[Path, int]:
    """{file: modification time [ns]} of every file under ``out`` (empty if it does not exist)."""
    return {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} if out.is_dir() else {}


def _findings(out: Path, result: Any) -> list[dict[str, Any]]:
    path = out / "results.json"
    if path.is_file():
        found = json.loads(path.read_text()).get("findings")
        if isinstance(found, list):
            return found
    return list(getattr(result, "findings", None) or [])


@dataclass(frozen=True)
class Study:
    """One study of the registry.

    Attributes
    ----------
    name : str
        The name on the command line (``windcontrol study NAME``).
    description : str
        One line for ``windcontrol study --list``.
    module : str
        The module (below ``windcontrol.studies``) that holds ``run(settings, out, progress=...)``.
    settings_module : str
        The module (below ``windcontrol.studies``) that holds the settings class.
    settings_class : str
        The name of the settings class; it has ``quick(seed)`` and, unless ``default`` says otherwise, a ``seed``
        keyword.
    default : Callable[[type, Any, int], Any] | None
        ``default(settings_class, settings_module, seed)`` builds the full-size settings, where ``cls(seed=seed)``
        does not (None: ``cls(seed=seed)``).
    """

    name: str
    description: str
    module: str
    settings_module: str
    settings_class: str
    default: Callable[[type, Any, int], Any] | None = None

    def _import(self, module: str) -> Any:
        return importlib.import_module(f"windcontrol.studies.{module}")

    def settings_type(self) -> type:
        """The settings class (imports the study)."""
        return getattr(self._import(self.settings_module), self.settings_class)

    def settings(self, seed: int, quick: bool = False) -> Any:
        """The study's settings: ``quick(seed)`` (reduced sizes) or its full-size default, both seeded by ``seed``."""
        cls = self.settings_type()
        if quick:
            return cls.quick(seed=seed)
        if self.default is not None:
            return self.default(cls, self._import(self.settings_module), seed)
        return cls(seed=seed)

    def stages(self) -> tuple[str, ...] | None:
        """The stages the study reports to ``progress``, in order (the ``STAGES`` of its module or of its settings
        module), or None where it does not declare them (imports the study)."""
        for module in (self.module, self.settings_module):
            stages = getattr(self._import(module), "STAGES", None)
            if stages is not None:
                return tuple(stages)
        return None

    def run(self, settings: Any, out: str | Path, progress: Callable[[str], None] | None = None) -> StudyResult:
        """Run the study with ``settings`` and write its report under ``out``; ``progress(stage)`` after each stage.
        Returns its :class:`StudyResult` (the study's own result in ``.result``)."""
        out = Path(out)
        before = _snapshot(out)
        result = self._import(self.module).run(settings, out, progress=progress)
        files = tuple(sorted(p for p, t in _snapshot(out).items() if before.get(p) != t))
        return StudyResult(self.name, getattr(result, "report_path", None), _findings(out, result), files, result)


def _dtd_default(cls: type, module: Any, seed: int) -> Any:
    from windcontrol.tuning.dtd import AutotuneSettings

    return cls(autotune=AutotuneSettings(seed=seed))


#: The studies, in the order ``--list`` prints them and the unknown-name error names them.
STUDIES: tuple[Study, ...] = (
    Study("novak1995", "Novak et al. (1995) on the nwp400 turbine: identify, design, compare (linear and "
          "non-linear)", "novak1995", "novak1995", "NovakSettings"),
    Study("dtd-autotune", "drive-train damper: manual (model-based) vs automatically tuned, shaft-torque DELs on "
          "drive-train variants of the NREL 5-MW", "dtd_autotune", "dtd_autotune_report", "StudySettings",
          _dtd_default),
    Study("crane", "electro-hydraulic crane swing (Andersson & Majuri 2011): estimation and control on a second "
          "plant", "crane", "crane", "CraneSettings"),
    Study("emulator", "emulator validation: the real-time loop against the virtual rig through its serial ports",
          "emulator_validation", "emulator_validation", "ValidationSettings"),
    Study("predictive", "predictive and cyclic pitch (Bottasso): PID, LQR, NMPC and RAPC on gusts, iced rotor, "
          "collective vs cyclic", "predictive_study", "predictive_study", "PredictiveSettings"),
    Study("full-range", "full-range operation: supervisor state diagram, yaw logic, constant-speed vs "
          "constant-TSR energy yield", "full_range", "full_range", "FullRangeSettings"),
    Study("rosco", "windcontrol against ROSCO side by side on the same plant and Kaimal winds", "rosco_study",
          "rosco_study", "RoscoSettings"),
)


def study_names() -> tuple[str, ...]:
    """The names of the registered studies, in registry order."""
    return tuple(s.name for s in STUDIES)


def study(name: str) -> Study:
    """The registered study called ``name``; a ``ConfigError`` naming the known ones where there is none."""
    for s in STUDIES:
        if s.name == name:
            return s
    raise ConfigError(f"study: expected one of {list(study_names())}, found {name!r}")
