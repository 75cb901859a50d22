"""One FMU loaded by fmpy as an importer loads it (its archive unpacked, its binary opened, the
FMI functions called), with variables by name from its own modelDescription.xml; FMI 3 and
FMI 2 behind one small interface for synth fmu-test."""

from __future__ import annotations

import contextlib
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from synth.errors import GenerationError


@dataclass
class Slave:
    """An instantiated FMU: name -> value reference, and the fmpy object."""
    fmu: object
    version: int
    vr: dict[str, int]
    state_names: tuple[str, ...]            # the outputs that are the controller state
    unzipped: Path
    _open: bool = field(default=True)

    def set(self, values: dict[str, float]) -> None:
        names = list(values)
        refs = [self.vr[k] for k in names]
        vals = [values[k] for k in names]
        if self.version == 3:
            self.fmu.setFloat64(refs, vals)         # type: ignore[attr-defined]
        else:
            self.fmu.setReal(refs, vals)            # type: ignore[attr-defined]

    def get(self, names) -> list[float]:
        refs = [self.vr[k] for k in names]
        return list(self.fmu.getFloat64(refs) if self.version == 3     # type: ignore[attr-defined]
                    else self.fmu.getReal(refs))                        # type: ignore[attr-defined]

    def status(self) -> int:
        ref = [self.vr["status"]]
        return int((self.fmu.getInt32(ref) if self.version == 3       # type: ignore[attr-defined]
                    else self.fmu.getInteger(ref))[0])                  # type: ignore[attr-defined]

    def initialize(self, parameters: dict[str, float]) -> None:
        f = self.fmu
        if self.version == 3:
            f.enterInitializationMode(startTime=0.0)    # type: ignore[attr-defined]
        else:
            f.setupExperiment(startTime=0.0)            # type: ignore[attr-defined]
            f.enterInitializationMode()                 # type: ignore[attr-defined]
        self.set(parameters)
        f.exitInitializationMode()                      # type: ignore[attr-defined]

    def do_step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)     # type: ignore[attr-defined]

    def close(self) -> None:
        if self._open:
            self._open = False
            with contextlib.suppress(Exception):        # fmpy raises on a status other than OK
                self.fmu.terminate()                    # type: ignore[attr-defined]
            self.fmu.freeInstance()                     # type: ignore[attr-defined]
            shutil.rmtree(self.unzipped, ignore_errors=True)


def load_slave(path: Path, unzip: Path, version: int) -> Slave:
    """Unpack, read and instantiate the co-simulation FMU at ``path`` (FMI ``version``)."""
    try:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
    except ImportError:
        raise GenerationError("synth fmu-test runs the FMUs under fmpy: pip install 'fmpy>=0.3.20,<0.4'") from None
    md = read_model_description(str(path))
    folder = Path(extract(str(path), unzipdir=str(unzip)))
    cls = FMU3Slave if version == 3 else FMU2Slave
    fmu = cls(guid=md.guid, unzipDirectory=str(folder), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    states = tuple(v.name for v in md.modelVariables if v.causality == "output" and v.name not in ("u", "status"))
    return Slave(fmu=fmu, version=version, vr=vr, state_names=states, unzipped=folder)
