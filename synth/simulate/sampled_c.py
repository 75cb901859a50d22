"""The sampled-data loop in compiled code: whole blocks of samples without Python per sample.

The loop of :mod:`synth.simulate.sampled` costs about 225 us of Python per sample; the C it
calls costs about 3 us. Here the same loop is one C function (templates/sim/sampled_loop.c.j2)
compiled with

* the generated package's own objects (its verified ``make shared`` build): every sample
  calls each agent's ``<name>_<agent>_step``, the code that ships;
* CasADi's C code generation of the plants of the case (``synth_plant.c``): one classical
  RK4 substep of the plants with u held, the same expression as the Python path's, and the
  leader y0(t) (and under ``leader: input`` the reference vector fed to step).

The summary is taken from what step returns (zbar, u) and the states, with the funnels
rho, beta_1, beta_2, beta passed in as their exponentials; only the last row (t_K or the
failing sample) is evaluated again, through ``<name>_network_eval``, as the Python path
evaluates every stored row. A failure comes back as raw values (agent, status, zeta_filter,
zeta_track, the sample) and is worded by :func:`synth.simulate.sampled._step_failure`, the
same function the Python path uses, so both give the same report.

The compiled library is cached next to the packages (``<cache>/sampled-loops/<hash>``), keyed
by the hash of its sources and of the package objects it links; it does not depend on Ts.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import jinja2
import numpy as np

from synth.analysis.bounds import guaranteed_bounds
from synth.atomic import remove_tree
from synth.emit.build import compiler
from synth.emit.private import private_folder, trusted_root
from synth.errors import GenerationError, SimulationError
from synth.law.backstepping import DerivedLaw, reference_function
from synth.simulate.closed_loop import ClosedLoop, state_label
from synth.simulate.records import AgentSummary, Failure, Run, SolverStats
from synth.spec import expr as ex
from synth.status import DESCRIPTIONS

KEEP = 32                  # compiled loops kept in the cache
STALE_BUILD = 3600.0       # s: a temporary build folder this old was left by a killed process
BLOCK_WORK = 60_000        # plant substeps + samples per block: about 0.1 s, so progress and Ctrl-C are prompt
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wl,-Bsymbolic")
_I64, _PD = ctypes.c_int64, ctypes.POINTER(ctypes.c_double)
C_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def plant_functions(law: DerivedLaw, cl: ClosedLoop) -> list[ca.Function]:
    """The CasADi Functions the loop calls: ``synth_loop_plant(z, h) -> z'`` (one RK4 substep
    of the plants, z = [x; t; u], u carried unchanged: the Python path's expression with h an
    input), ``synth_loop_leader(t) -> y0`` and, under ``leader: input``, ``synth_loop_reference``."""
    L = cl.layout
    xi = L.index_arrays()["x"].ravel()
    nx = len(xi)
    tt = ca.SX.sym("tt")
    u = ca.SX.sym("u", L.N)
    Xs = ca.SX.sym("Xs", nx)
    s = ca.SX.zeros(L.size)
    for k, j in enumerate(xi):
        s[int(j)] = Xs[k]
    f = ca.Function("f", [tt, Xs, u], [cl.plant(tt, s, u)[xi.tolist()]])
    z = ca.SX.sym("z", nx + 1 + L.N)
    h = ca.SX.sym("h")
    x, t, uz = z[:nx], z[nx], z[nx + 1:]
    k1 = f(t, x, uz)
    k2 = f(t + h / 2, x + h / 2 * k1, uz)
    k3 = f(t + h / 2, x + h / 2 * k2, uz)
    k4 = f(t + h, x + h * k3, uz)
    step = ca.Function("synth_loop_plant", [z, h],
                       [ca.vertcat(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h, uz)])
    ts = ca.SX.sym("t")
    out = [step, ca.Function("synth_loop_leader", [ts], [ex.to_casadi(law.design.y0, {"t": ts})])]
    if law.design.leader_input:
        ref = reference_function(law.design)
        out.append(ca.Function("synth_loop_reference", [ts], [ref(ts)]))
    return out


def render_sources(law: DerivedLaw, cl: ClosedLoop, module, triggered: tuple[tuple[int, int], ...] = ()
                   ) -> dict[str, str]:
    """The loop's C sources: ``synth_plant.c``/``.h`` (CasADi) and ``sampled_loop.c`` (the template).
    ``triggered``: the edges (sender, receiver) that send on events (synth.simulate.trigger_loop)."""
    funcs = plant_functions(law, cl)
    gen = ca.CodeGenerator("synth_plant.c", {"with_header": True})
    for fn in funcs:
        gen.add(fn)
    plant_c = gen.dump()        # self-contained; the loop includes the declarations below
    plant_h = ("#ifndef casadi_real\n#define casadi_real double\n#endif\n"
               "#ifndef casadi_int\n#define casadi_int long long int\n#endif\n"
               + "".join(declaration(fn) for fn in funcs))
    L = cl.layout
    # the network's edges (synth.simulate.lags): every agent's in-edges in y_nbr order, then the
    # leader edges of the pinned agents under `leader: input`
    edge0 = np.cumsum([0] + [len(a.neighbors) for a in law.agents]).tolist()
    pinned = [i for i, w in enumerate(module.AGENTS) if w.y0_input]
    agents = [{"c_name": w.c_name, "d": a.d, "offset": L.offset[i],
               "neighbors": list(a.neighbors), "y0_input": bool(w.y0_input), "edge0": edge0[i],
               "leader_edge": edge0[-1] + pinned.index(i) if i in pinned else None,
               "nbr_trig": [triggered.index((j, i)) if (j, i) in triggered else None for j in a.neighbors]}
              for i, (a, w) in enumerate(zip(law.agents, module.AGENTS))]
    P = law.design.name
    # Only C identifiers reach the C (the design and agent names are; a case name need not be).
    for ident in (P, *(a["c_name"] for a in agents)):
        if not C_IDENT.fullmatch(ident):
            raise GenerationError(f"{ident!r} is not a C identifier; the compiled loop cannot name it")
    trig = [{"index": e, "sender": j, "label": f"{agents[j]['c_name']} -> {agents[i]['c_name']}"}
            for e, (j, i) in enumerate(triggered)]
    ctx = {"P": P, "M": P.upper(), "n": L.n, "N": L.N, "size": L.size, "agents": agents, "trig": trig,
           "leader_input": bool(law.design.leader_input),
           "has_u_max": "u_command" in (module.CONTROL_DTYPE.names or ()),
           "sz_arg": max(fn.sz_arg() for fn in funcs), "sz_res": max(fn.sz_res() for fn in funcs),
           "sz_iw": max(fn.sz_iw() for fn in funcs), "sz_w": max(fn.sz_w() for fn in funcs)}
    text = resources.files("synth.templates").joinpath("sim", "sampled_loop.c.j2").read_text(encoding="utf-8")
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True, autoescape=False)
    loop_c = env.from_string(text).render(ctx)
    return {"synth_plant.c": plant_c, "synth_plant.h": plant_h, "sampled_loop.c": loop_c}


def declaration(fn: ca.Function) -> str:
    return (f"int {fn.name()}(const casadi_real** arg, casadi_real** res, casadi_int* iw, "
            f"casadi_real* w, int mem);\n")


@dataclass(frozen=True)
class LoopBuild:
    """A compiled loop: its folder and the library in it."""
    folder: Path
    library: Path


def package_objects(package: Path) -> list[Path]:
    objs = sorted((package / "build" / "pic").glob("*.o"))
    if not objs:
        raise GenerationError(f"{package} has no built objects (build/pic/*.o); rebuild it with `make shared`")
    return objs


def loop_key(sources: dict[str, str], package: Path, objs: list[Path], prefix: bytes = b"") -> bytes:
    """What names a compiled loop in the cache: ``prefix`` (the toolchain, where it matters), the
    sources, the package's objects it links, and the package's folder."""
    parts = [prefix]
    for name in sorted(sources):
        parts.append(name.encode() + b"\0" + sources[name].encode() + b"\0")
    for o in objs:
        parts.append(o.name.encode() + b"\0" + o.read_bytes() + b"\0")
    parts.append(str(package).encode())
    return b"".join(parts)


def cached_library(kind: str, key: bytes, lib_name: str, build: Callable[[Path], None]) -> Path:
    """The library ``lib_name`` in ``<cache>/<kind>/<sha256(key)>``: used when it is there, else
    made by ``build(tmp)`` in a private temporary folder that is then renamed into place (two
    processes may build it at once: the first rename wins, the other's folder is removed)."""
    root = private_folder(trusted_root() / kind)
    folder = root / hashlib.sha256(key).hexdigest()[:16]
    lib = folder / lib_name
    if lib.is_file() and not lib.is_symlink():
        try:
            os.utime(folder)
            return lib
        except FileNotFoundError:       # pruned by another process since: built again below
            pass
    # A folder of its own (mkdtemp: 0700, a unique name): two threads of one process, or two
    # processes, may build the same library at once (a campaign's samples share one).
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.{os.getpid()}.", suffix=".tmp", dir=root))
    try:
        build(tmp)
    except BaseException:
        remove_tree(tmp)
        raise
    try:
        os.rename(tmp, folder)
    except OSError:                 # another process built it first
        remove_tree(tmp)
    prune(root, keep=folder)
    return lib


def build_loop(sources: dict[str, str], package: Path) -> LoopBuild:
    """Compile ``sources`` with the package's objects into a cached shared library."""
    objs = package_objects(package)

    def build(tmp: Path) -> None:
        cc = compiler()
        if cc is None:
            raise GenerationError("no C compiler (cc, gcc or clang) for the compiled sampled loop; install one, "
                                  "or use the Python loop")
        for name in ("synth_plant.h", "synth_plant.c", "sampled_loop.c"):
            (tmp / name).write_text(sources[name], encoding="utf-8")
        # CasADi's file is its own (warnings are not synth's to fix); the loop is strict C99.
        cmd = [cc, *CFLAGS, "-Wall", "-Wextra", "-pedantic", "-I", str(package), "-o", "libsampled.so",
               "sampled_loop.c", "synth_plant.c", *map(str, objs), "-lm"]
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0:
            raise GenerationError(f"the compiled sampled loop does not build ({' '.join(cmd[:6])} ...):\n"
                                  + proc.stderr.strip()[-4000:])

    lib = cached_library("sampled-loops", loop_key(sources, package, objs), "libsampled.so", build)
    return LoopBuild(lib.parent, lib)


def prune(root: Path, keep: Path) -> None:
    """Keep the KEEP most recently used libraries of ``root`` (``keep`` among them), and remove the
    temporary build folders that a killed process left (each build has its own, named by mkdtemp)."""
    entries = sorted((e for e in root.iterdir() if e.is_dir() and not e.is_symlink() and not e.name.startswith(".")
                      and e != keep), key=lambda e: e.stat().st_mtime, reverse=True)
    now = time.time()
    left = [e for e in root.iterdir() if e.name.startswith(".") and e.name.endswith(".tmp") and e.is_dir()
            and not e.is_symlink() and now - e.stat().st_mtime > STALE_BUILD]
    for e in entries[KEEP - 1:] + left:
        try:
            remove_tree(e)
        except FileNotFoundError:       # another synth process pruned it at the same moment
            pass


_LIBS: dict[Path, ctypes.CDLL] = {}


class CompiledLoop:
    """The compiled loop of one case: call :meth:`run` for every block of samples."""

    def __init__(self, law: DerivedLaw, cl: ClosedLoop, backend, triggered: tuple[tuple[int, int], ...] = ()
                 ) -> None:
        self.layout = cl.layout
        self.triggered = triggered
        sources = render_sources(law, cl, backend.mod, triggered)
        self.build = build_loop(sources, backend.folder)
        # One handle per library and process: loading it again would map another copy.
        lib = _LIBS.get(self.build.library)
        if lib is None:
            lib = _LIBS[self.build.library] = ctypes.CDLL(str(self.build.library))
        fn = lib.synth_sampled_run
        fn.restype = ctypes.c_int32
        fn.argtypes = [ctypes.c_double, _I64, _I64, _I64, _I64, _I64, _PD, _PD, _PD, _PD,
                       ctypes.POINTER(_I64), _PD, ctypes.POINTER(ctypes.c_int32), _PD, _I64]
        if triggered:       # the edges' trigger parameters and states, zlast, counts, times, max_age
            fn.argtypes += [ctypes.c_void_p, ctypes.c_void_p, _PD, ctypes.POINTER(_I64), _PD, _PD]
        self._fn = fn
        rows = lib.synth_network_rows
        rows.restype = None
        rows.argtypes = [_I64, _PD, _PD, _PD, ctypes.POINTER(ctypes.c_int32)]
        self._rows = rows
        b = guaranteed_bounds(law.design)
        self.bounds = np.array([v for e in (b.rho, b.beta1, b.beta2, b.beta) for v in (e.A, e.iota, e.B)],
                               dtype=float)

    def run(self, Ts: float, k0: int, k1: int, K: int, m: int, every: int, s: np.ndarray,
            summary: np.ndarray, rec: np.ndarray, fail: np.ndarray, lags=None, trig=None) -> tuple[int, int]:
        """Samples k0..k1-1; returns (code, rows stored in rec). ``s`` and ``summary`` are updated.
        ``lags``: a network's (lag table (E x K int32), history buffer (depth x N n)), or None.
        ``trig``: the triggered edges' tables (:class:`synth.simulate.trigger_loop.TriggerTables`)."""
        n_rec = _I64(0)

        def p(a: np.ndarray):
            return a.ctypes.data_as(_PD)
        lag_p, hist_p, depth = None, None, 0
        if lags is not None:
            lag_p = lags[0].ctypes.data_as(ctypes.POINTER(ctypes.c_int32))
            hist_p, depth = p(lags[1]), len(lags[1])
        extra = trig.arguments() if self.triggered else ()
        code = self._fn(Ts, k0, k1, K, m, every, p(self.bounds), p(s), p(summary), p(rec),
                        ctypes.byref(n_rec), p(fail), lag_p, hist_p, depth, *extra)
        return int(code), int(n_rec.value)

    def law_signals(self, t: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        """The law's signals at the rows (t, y) through ``<name>_network_eval``, as
        :func:`synth.simulate.signals.trajectory_signals` takes them from the backend: (T, N)
        each, NaN where an agent's law failed (zbar and zeta_filter keep their value; u and
        u_command are the C's, 0 there)."""
        T, N = len(t), self.layout.N
        tt = np.ascontiguousarray(t, dtype=float)
        yy = np.ascontiguousarray(y, dtype=float)
        out = np.zeros((T, 8, N))
        st = np.zeros((T, N), dtype=np.int32)
        self._rows(T, tt.ctypes.data_as(_PD), yy.ctypes.data_as(_PD), out.ctypes.data_as(_PD),
                   st.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)))
        bad = st != 0
        sig = {}
        for j, key in enumerate(("nu", "zbar", "zeta_filter", "u", "ubar", "chi_dot", "zeta_track", "u_command")):
            v = out[:, j, :]
            sig[key] = v if key in ("zbar", "zeta_filter", "u", "u_command") else np.where(bad, np.nan, v)
        return sig


def supports(be, noise) -> bool:
    """True when the compiled loop can run this backend: the generated C built by its Makefile
    (its objects are what the loop links), and no measurement noise (a Python callable)."""
    return (noise is None and hasattr(be, "mod") and hasattr(be, "folder") and hasattr(be.mod, "AGENTS")
            # the loop's C reads and writes the Nussbaum state chi and no other: a law without chi, or
            # with states w of its own (saturation: auxiliary), runs the Python loop
            and "chi" in (be.mod.STATE_DTYPE.names or ()) and "w" not in (be.mod.STATE_DTYPE.names or ())
            and any((Path(be.folder) / "build" / "pic").glob("*.o")))


# long: one loop over blocks with its record, progress and the failure's wording.
def integrate_compiled(law: DerivedLaw, cl: ClosedLoop, be, names, K: int, Ts: float,
                       grid: np.ndarray, *, m: int, thin_above: int,
                       step_failure: Callable, progress: Callable[[float], None] | None = None,
                       loop: CompiledLoop | None = None, lags: np.ndarray | None = None, trig=None) -> Run:
    """The sampled-data loop of :func:`synth.simulate.sampled.integrate_sampled`, compiled.

    ``K`` samples of period ``Ts``; ``m`` is the plants' substeps per sample; a failed step is
    worded by ``step_failure(names, statuses, t, Ts, zeta_filter, zeta_track)`` from every
    agent's values at the failing sample; ``progress(t)`` is called after every block with the
    simulated time reached; ``loop`` is the compiled loop of this case when the caller has it
    (benchmarks/sampled.py times the run without the build). Returns the same record as the
    Python loop, with ``summary`` taken at every sample. ``lags`` (E x K, int32): a network's lag
    table (:func:`synth.simulate.lags.lag_table`). ``trig``: the event-triggered edges' tables
    (:class:`synth.simulate.trigger_loop.TriggerTables`), updated in place."""
    loop = loop if loop is not None else CompiledLoop(law, cl, be, () if trig is None else trig.edges)
    L = cl.layout
    every = max(1, int(round((grid[1] - grid[0]) / Ts))) if len(grid) > 1 and K > thin_above else 1
    s = cl.x0.astype(float).copy()
    summary = np.zeros(L.N * 9)
    fail = np.zeros(2 + 3 * L.N)
    block = max(1, BLOCK_WORK // (1 + m))
    rec = np.zeros((block // every + 2, L.size + 1))
    ts, ys = [np.zeros(1)], [s[None, :].copy()]
    wall = time.perf_counter()
    failure, k_end, code = None, K, 0
    net = None
    if lags is not None:
        lags = np.ascontiguousarray(lags, dtype=np.int32)
        depth = int(lags.max(initial=0)) + 1
        net = (lags, np.zeros((depth, L.N * L.n)))
    for k0 in range(0, K, block):
        k1 = min(K, k0 + block)
        code, nrec = loop.run(Ts, k0, k1, K, m, every, s, summary, rec, fail, net, trig)
        if nrec:
            ts.append(rec[:nrec, 0].copy())
            ys.append(rec[:nrec, 1:].copy())
        if code != 0:
            k_end = int(fail[0])
            t = k_end * Ts
            if code == 3:
                raise SimulationError(f"the trigger reported {DESCRIPTIONS.get(int(fail[2]), int(fail[2]))} at "
                                      f"t = {t:.6g} s")
            if code == 1:
                N = L.N
                failure = step_failure(names, [int(v) for v in fail[2:2 + N]], t, Ts, fail[2 + N:2 + 2 * N].copy(),
                                       fail[2 + 2 * N:].copy())
            else:
                bad = int(fail[1])
                i, label = state_label(L, bad)
                failure = Failure("non-finite state", names[i], t + Ts, f"state[{bad}]",
                                  f"non-finite state at t = {t + Ts:.6g} s: agent {names[i]}, "
                                  f"state[{bad}] ({label}) (sample period {Ts:g} s)")
            break
        if progress is not None:
            progress(k1 * Ts)
    t_arr, y_arr = np.concatenate(ts), np.concatenate(ys)
    if failure is not None and every > 1 and K and t_arr[-1] < k_end * Ts:
        t_arr = np.append(t_arr, k_end * Ts)     # the last sample before the failure, for the plots
        y_arr = np.vstack([y_arr, s[None, :]])
    stats = SolverStats(method=f"sampled Ts={Ts:g} (C step + RK4 plant, compiled loop)",
                        nfev=L.N * (K if failure is None else k_end + 1), njev=0, nlu=0,
                        steps=K if failure is None else k_end, wall_time=time.perf_counter() - wall)
    sm = summary.reshape(L.N, 9)
    agents = tuple(AgentSummary(agent=nm, zbar_over_rho=float(r[0]), delta_over_beta1=float(r[1]),
                                eps_over_beta2=float(r[2]), e_over_beta=float(r[3]), peak_u=float(r[4]),
                                peak_chi=float(r[5]), final_e=float(r[6]), peak_u_command=float(r[7]),
                                u_saturated_time=float(r[8])) for nm, r in zip(names, sm))
    return Run(t=t_arr, y=y_arr, on_grid=np.ones(len(t_arr), dtype=bool), stats=stats, failure=failure,
               summary=agents, law_signals=loop.law_signals(t_arr, y_arr))
