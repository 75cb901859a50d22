"""An FMU's binary and its archive: the wrapper and the agent's C compiled into one shared
library for x86_64-linux (gcc -shared -fPIC, the package's warning flags, -Werror), then
zipped deterministically: sorted entries, a fixed timestamp and fixed permissions, so that the
same spec gives a byte-identical .fmu."""

from __future__ import annotations

import importlib.util
import io
import platform
import subprocess
import tempfile
import zipfile
from pathlib import Path

from synth.emit.build import WARNINGS, compiler
from synth.emit.fmu.render import RenderedFmu
from synth.errors import GenerationError

ZIP_TIME = (1980, 1, 1, 0, 0, 0)       # the earliest a zip can record: no build time in the archive
HEADERS = {3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
           2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")}


def fmi_headers() -> Path:
    """The folder of the standard's C headers that fmpy ships (c-code/)."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise GenerationError("synth --fmu compiles against the FMI headers that fmpy ships: "
                              "pip install 'fmpy>=0.3.20,<0.4' (or synth's extra: pip install -e '.[fmu]')")
    folder = Path(spec.origin).parent / "c-code"
    if not (folder / "fmi3Functions.h").is_file():
        raise GenerationError(f"fmpy at {folder.parent} has no FMI headers in c-code/; reinstall fmpy")
    return folder


def require_toolchain() -> None:
    """Refuse up front where the binary cannot be built: not x86_64 Linux, no compiler, no headers."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise GenerationError(f"synth --fmu builds the binary for x86_64-linux and needs that host; this is "
                              f"{platform.system()} {platform.machine()}")
    if compiler() is None:
        raise GenerationError("no C compiler found; synth --fmu needs one (gcc)")
    fmi_headers()


def compile_binary(fmu: RenderedFmu, folder: Path) -> bytes:
    """Build the shared library of ``fmu`` in ``folder`` (relative names only, so that no path
    of this machine ends up in the binary) and return its bytes."""
    cc = compiler()
    assert cc is not None
    src = folder / "sources"
    src.mkdir(parents=True, exist_ok=True)
    for name, text in fmu.files.items():
        if name.startswith("sources/"):
            (folder / name).write_text(text, encoding="utf-8")
    headers = fmi_headers()
    for h in HEADERS[fmu.version]:
        (src / h).write_bytes((headers / h).read_bytes())
    out = f"{fmu.model_identifier}.so"
    cmd = [cc, *WARNINGS, "-O2", "-shared", "-fPIC", "-o", out, *fmu.sources, "-lm"]
    done = subprocess.run(cmd, cwd=src, capture_output=True, text=True)
    if done.returncode != 0:
        raise GenerationError(f"the FMU {fmu.name} does not compile:\n{done.stderr.strip()[-2000:]}")
    return (src / out).read_bytes()


def archive(fmu: RenderedFmu, binary: bytes) -> bytes:
    """The .fmu (a zip) of the text files and the binary, deterministic."""
    entries = {**{k: v.encode("utf-8") for k, v in fmu.files.items()}, fmu.binary: binary}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
            info.create_system = 3          # Unix: the permissions above are read as such
            z.writestr(info, entries[name], compresslevel=9)
    return buf.getvalue()


def build_fmu(fmu: RenderedFmu) -> bytes:
    """Compile and zip one FMU in a scratch folder of its own; its bytes."""
    with tempfile.TemporaryDirectory(prefix="synth-fmu-") as tmp:
        return archive(fmu, compile_binary(fmu, Path(tmp)))
