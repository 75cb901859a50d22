"""The continuous-time closed loop in compiled code: SUNDIALS CVODE over the generated C.

scipy's Radau steps in Python and calls the C and the Jacobian from Python: one step costs
about 100 times the evaluations it needs. Here the whole horizon is one C function
(templates/sim/cvode_loop.c.j2), compiled with

* the generated package's own objects: the right-hand side calls ``<name>_network_eval``, the
  law that ships, as :class:`~synth.simulate.rhs.NetworkRhs` does from Python;
* CasADi's C code generation of the rest: the plants and the filters' chains assembled from the
  C's outputs (``synth_cv_assemble``, the same Function NetworkRhs evaluates), the closed loop's
  exact Jacobian (``synth_cv_jac``, what Radau is given) and the funnel coordinates
  (``synth_cv_monitor``, what Radau checks at every step);
* SUNDIALS' CVODE from Debian's ``libsundials-dev``: BDF, Newton, the dense linear solver.

Every accepted step is recorded and checked as Radau's are (a non-finite state, a funnel left,
the step limit), and the funnels' edges are also CVODE root functions, so a funnel left between
two steps is located where it is left. A non-OK status of the C makes the right-hand side fail
recoverably, so CVODE retries a shorter step (Radau sees a NaN). The output grid is filled from
CVODE's interpolant. Failures come back as raw codes and are worded by the functions Radau's
failures are worded by (synth.simulate.integrator), so the blame is the same code.

The library is cached beside the packages (``<cache>/cvode-loops/<hash>``), keyed by its sources
and the package objects it links. The plants' true numbers are not in its sources: they are an
input of every run (the lifted closed loop's ``params``), so a campaign's samples share it.
"""

from __future__ import annotations

import ctypes
import functools
import os
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import casadi as ca
import jinja2
import numpy as np

from synth.atomic import remove_tree
from synth.emit.build import compiler
from synth.errors import GenerationError
from synth.simulate import integrator as radau
from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.rhs import NetworkRhs, assembly
from synth.simulate.sampled_c import C_IDENT, cached_library, declaration, loop_key, package_objects

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wl,-Bsymbolic")
WARNINGS = ("-Wall", "-Wextra", "-Werror", "-pedantic")
LIBS = ("-lsundials_cvode", "-lsundials_sunlinsoldense", "-lsundials_sunmatrixdense", "-lsundials_nvecserial",
        "-lsundials_generic", "-lm")
LIBRARY = "libcvode_loop.so"
# SUNDIALS 7 renamed libsundials_generic to libsundials_core (the template's #if covers its API).
CORE_LIBS = tuple("-lsundials_core" if x == "-lsundials_generic" else x for x in LIBS)
# Where a system's SUNDIALS headers are: their version is part of a loop's cache key.
_CONFIG_DIRS = ("/usr/include", "/usr/local/include")
CODES = {0: "done", 1: "funnel", 2: "root", 3: "step limit", 4: "non-finite state", 5: "solver", 6: "setup",
         7: "full", 8: "jacobian"}
_I64, _PD = ctypes.c_int64, ctypes.POINTER(ctypes.c_double)


class SundialsMissing(GenerationError):
    """SUNDIALS' CVODE (headers or libraries) is not installed: the default integrator then
    falls back to Radau (synth.simulate.continuous); ``--integrator cvode`` refuses."""


def unsupported(backend) -> str | None:
    """Why the compiled loop cannot run this backend (None: it can): it needs the generated C's
    network call in double precision, without a reference input computed in Python."""
    if backend is None or getattr(backend, "network_call", None) is None:
        return "it calls the generated C (backend 'c')"
    if getattr(backend, "_ref", None) is not None:
        return "the law takes the leader's reference as an input"
    if getattr(backend, "folder", None) is None:
        return "the package has no build folder"
    mod = backend.mod
    if ctypes.sizeof(mod.real) != 8:
        return "the package is in single precision"
    return None


def _named(name: str, f: ca.Function) -> ca.Function:
    ins = [ca.SX.sym(f"a{k}", f.sparsity_in(k)) for k in range(f.n_in())]
    return ca.Function(name, ins, f.call(ins))


def _ints(values) -> str:
    return ", ".join(str(int(v)) for v in values) or "0"


def render_sources(lifted: ClosedLoop, rhs: NetworkRhs, module, name: str) -> dict[str, str]:
    """The loop's C sources: ``synth_cv.c``/``.h`` (CasADi) and ``cvode_loop.c`` (the template).

    ``lifted`` is the case's lifted closed loop (:func:`synth.simulate.closed_loop.lifted_closed_loop`):
    the plants' numbers are an input of the library (``synth_cvode_run``'s p), not its code, so
    every sample of a campaign that draws them runs one library."""
    if lifted.params is None:
        raise ValueError("the compiled loop is generated from a lifted closed loop (lifted_closed_loop)")
    funcs = [_named("synth_cv_assemble", assembly(lifted, rhs.net)), _named("synth_cv_jac", lifted.jac),
             _named("synth_cv_monitor", lifted.monitor)]
    gen = ca.CodeGenerator("synth_cv.c", {"with_header": True})
    for fn in funcs:
        gen.add(fn)
    fns_c = gen.dump()
    fns_h = ("#ifndef casadi_real\n#define casadi_real double\n#endif\n"
             "#ifndef casadi_int\n#define casadi_int long long int\n#endif\n"
             + "".join(declaration(fn) for fn in funcs))
    if not C_IDENT.fullmatch(name):
        raise GenerationError(f"{name!r} is not a C identifier; the compiled loop cannot name it")
    sp = lifted.jac.sparsity_out(0)
    st_src = np.where(np.isin(np.arange(rhs._st_src.size), rhs._pads), -1, rhs._st_src)
    ctx = {"P": name, "M": name.upper(), "N": lifted.layout.N, "size": lifted.layout.size, "nnz": sp.nnz(),
           "np": lifted.params.size,
           "x_len": rhs._x_src.size, "st_len": st_src.size, "x_src": _ints(rhs._x_src),
           "st_src": _ints(st_src), "colind": _ints(sp.colind()), "row": _ints(sp.row()),
           "sz_iw": max(fn.sz_iw() for fn in funcs), "sz_w": max(fn.sz_w() for fn in funcs),
           "has_chi_dot": "chi_dot" in (module.CONTROL_DTYPE.names or ()),
           "has_u_command": "u_command" in (module.CONTROL_DTYPE.names or ())}
    text = resources.files("synth.templates").joinpath("sim", "cvode_loop.c.j2").read_text(encoding="utf-8")
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True, autoescape=False)
    return {"synth_cv.c": fns_c, "synth_cv.h": fns_h, "cvode_loop.c": env.from_string(text).render(ctx)}


# CasADi's file holds the plants and the closed loop's Jacobian as straight-line code. gcc's
# register allocation grows faster than the code: at order 6 (1.3 MB of C) -O2 took 31 s and -O1
# 30 s, -O0 2.2 s (measured), where the run itself took 0.4 s either way; 0.25 MB took 3.2 s at -O2.
# Above this size the file is compiled unoptimised; below it (the paper's file is 0.03 MB) optimised.
OPTIMIZE_BELOW = 200_000


def casadi_optimization(text: str) -> str:
    """gcc's optimisation flag for CasADi's generated file of the loop (see OPTIMIZE_BELOW)."""
    return "-O2" if len(text) < OPTIMIZE_BELOW else "-O0"


@functools.cache
def _toolchain(cc: str) -> bytes:
    """What a loop's library depends on besides its sources: the compiler's version, the flags
    and libraries, and SUNDIALS' version (its sundials_config.h). An upgraded compiler or SUNDIALS
    (a new soname) is a new cache entry, never a library that no longer loads."""
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    dirs = [*(d for v in ("CPATH", "C_INCLUDE_PATH") for d in os.environ.get(v, "").split(os.pathsep) if d),
            *_CONFIG_DIRS]
    config = b""
    for d in dirs:
        try:
            config = (Path(d) / "sundials" / "sundials_config.h").read_bytes()
            break
        except OSError:
            continue
    return "\0".join([version, *CFLAGS, *WARNINGS, *LIBS]).encode() + b"\0" + config


@functools.cache
def sundials_installed() -> bool:
    """Whether SUNDIALS' CVODE is here as the compiled loop uses it: a program that includes its
    header builds and links its libraries (what .ci/run probes before it installs them)."""
    cc = compiler()
    if cc is None:
        return False
    probe = "#include <cvode/cvode.h>\nint main(void) { return 0; }\n"
    for libs in (LIBS, CORE_LIBS):
        with tempfile.TemporaryDirectory(prefix="synth-sundials-") as tmp:
            done = subprocess.run([cc, "-x", "c", "-", "-o", str(Path(tmp) / "probe"), *libs], input=probe,
                                  capture_output=True, text=True)
        if done.returncode == 0:
            return True
    return False


def build_loop(sources: dict[str, str], package: Path) -> Path:
    """Compile ``sources`` with the package's objects into a cached shared library; its path."""
    cc = compiler()
    if cc is None:
        raise GenerationError("no C compiler (cc, gcc or clang) for the compiled loop; install one, "
                              "or use --integrator radau")
    objs = package_objects(package)

    def build(tmp: Path) -> None:
        for key, text in sources.items():
            (tmp / key).write_text(text, encoding="utf-8")
        # CasADi's file is compiled on its own, without warnings (they are not synth's to fix).
        compile_casadi = [cc, "-std=c99", casadi_optimization(sources["synth_cv.c"]), "-fPIC", "-w", "-c",
                          "synth_cv.c", "-o", "synth_cv.o"]
        link = [cc, *CFLAGS, *WARNINGS, "-I", str(package), "-o", LIBRARY, "cvode_loop.c", "synth_cv.o",
                *map(str, objs)]
        for cmd in (compile_casadi, link + list(LIBS)):
            proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
            if proc.returncode != 0 and cmd[-1] == LIBS[-1] and "sundials_generic" in proc.stderr:
                proc = subprocess.run(link + list(CORE_LIBS), cwd=tmp, capture_output=True, text=True)
            if proc.returncode != 0:
                if "cvode/cvode.h" in proc.stderr or "-lsundials" in proc.stderr:      # not installed: one line
                    raise SundialsMissing("the compiled loop needs SUNDIALS' CVODE (Debian: apt-get install "
                                          "libsundials-dev); or use --integrator radau")
                raise GenerationError(f"the compiled loop does not build ({' '.join(cmd[:6])} ...; it needs "
                                      "SUNDIALS' CVODE: apt-get install libsundials-dev):\n"
                                      + proc.stderr.strip()[-4000:])

    return cached_library("cvode-loops", loop_key(sources, package, objs, _toolchain(cc)), LIBRARY, build)


_LIBS: dict[Path, ctypes.CDLL] = {}


def _function(lib_path: Path):
    lib = _LIBS.get(lib_path)
    if lib is None:
        lib = _LIBS[lib_path] = ctypes.CDLL(str(lib_path))
    fn = lib.synth_cvode_run
    fn.restype = ctypes.c_int32
    fn.argtypes = [_PD, _PD, ctypes.c_double, _PD, _I64, ctypes.c_double, ctypes.c_double, _I64, _I64, _PD, _PD,
                   ctypes.POINTER(ctypes.c_uint8), _I64, ctypes.POINTER(_I64), ctypes.POINTER(_I64), _PD, _PD,
                   ctypes.c_char_p, _I64]
    rows = lib.synth_cv_rows
    rows.restype = None
    rows.argtypes = [_I64, _PD, _PD, _PD, ctypes.POINTER(ctypes.c_int32)]
    return fn, rows


class CvodeLoop:
    """The compiled loop of one case, built (or found in the cache) once."""

    def __init__(self, cl: ClosedLoop, rhs: NetworkRhs, backend, lifted: ClosedLoop) -> None:
        self.cl, self.rhs = cl, rhs
        sources = render_sources(lifted, rhs, backend.mod, rhs.law.design.name)     # refuses a loop not lifted
        assert lifted.params is not None
        # The plants' numbers, handed to every run (at least one entry: a pointer to read none from).
        self.params = np.ascontiguousarray(lifted.params if lifted.params.size else np.zeros(1), dtype=float)
        self.library = build_loop(sources, Path(backend.folder))
        try:
            self._fn, self._rows = _function(self.library)
        except OSError as exc:      # a library that does not load (a library it links is gone): built again
            remove_tree(self.library.parent)
            self.library = build_loop(sources, Path(backend.folder))
            try:
                self._fn, self._rows = _function(self.library)
            except OSError:
                raise GenerationError(f"the compiled loop does not load ({exc}); reinstall libsundials-dev, "
                                      "or use --integrator radau") from None

    def run(self, t_end: float, grid: np.ndarray, rtol: float, atol: float, max_steps: int):
        size = self.cl.layout.size
        cap = len(grid) + max_steps + 2
        ts, ys = np.empty(cap), np.empty((cap, size))
        og = np.zeros(cap, dtype=np.uint8)
        rows = _I64(0)
        stats = np.zeros(8, dtype=np.int64)
        info = np.zeros(4)
        bad = np.zeros(size)
        msg = ctypes.create_string_buffer(512)
        g = np.ascontiguousarray(grid, dtype=float)
        x0 = np.ascontiguousarray(self.cl.x0, dtype=float)
        code = self._fn(x0.ctypes.data_as(_PD), self.params.ctypes.data_as(_PD), float(t_end),
                        g.ctypes.data_as(_PD), len(g), rtol, atol,
                        int(max_steps), min(radau.PILOT_STEPS, int(max_steps)), ts.ctypes.data_as(_PD),
                        ys.ctypes.data_as(_PD), og.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8)), cap,
                        ctypes.byref(rows), stats.ctypes.data_as(ctypes.POINTER(_I64)), info.ctypes.data_as(_PD),
                        bad.ctypes.data_as(_PD), msg, len(msg))
        r = int(rows.value)
        return CODES.get(int(code), "setup"), ts[:r].copy(), ys[:r].copy(), og[:r].astype(bool), stats, info, \
            bad, msg.value.decode("utf-8", "replace").strip()

    def law_signals(self, t: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        """The law's signals at the rows (t, y) through ``<name>_network_eval``, as
        :func:`synth.simulate.signals.trajectory_signals` takes them from the C backend: (T, N)
        each, NaN where an agent's law failed (zbar and zeta_filter keep their value; u and
        u_command are the C's, 0 there)."""
        T, N = len(t), self.cl.layout.N
        tt = np.ascontiguousarray(t, dtype=float)
        yy = np.ascontiguousarray(y, dtype=float)
        out = np.zeros((T, 8, N))
        st = np.zeros((T, N), dtype=np.int32)
        self._rows(T, tt.ctypes.data_as(_PD), yy.ctypes.data_as(_PD), out.ctypes.data_as(_PD),
                   st.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)))
        bad = st != 0
        keys = ("nu", "zbar", "zeta_filter", "u", "ubar", "chi_dot", "zeta_track", "u_command")
        kept = ("zbar", "zeta_filter", "u", "u_command")
        return {key: out[:, j, :] if key in kept else np.where(bad, np.nan, out[:, j, :]) for j, key in enumerate(keys)}
