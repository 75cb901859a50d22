"""Helpers for the tests that compile generated C: generate a package once per session and
describe it to the C harnesses in tests/c/ through a generated ``harness_config.h``.

Used by test_c_safety.py, test_cross_compile.py and test_float_precision.py.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth import families
from synth.emit import generate
from synth.law.backstepping import derive
from synth.spec.model import load_spec

ROOT = Path(__file__).resolve().parents[1]
C_DIR = Path(__file__).resolve().parent / "c"
SPECS = ROOT / "specs"
WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]

# Every C99 <math.h> function the generated code may call, in double and float.
LIBM = frozenset(f + s for f in (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh",
    "acosh", "atanh", "exp", "expm1", "log", "log1p", "log10", "sqrt", "cbrt", "fabs", "pow",
    "fmin", "fmax", "floor", "ceil", "fmod", "erf", "hypot", "round", "trunc", "copysign",
    "sincos", "exp2", "log2") for s in ("", "f"))


@dataclass(frozen=True)
class Package:
    """A generated folder and what the harnesses need to know about it."""
    dir: Path
    prefix: str            # plant name = C prefix
    precision: str
    design: object
    law: object            # DerivedLaw

    @property
    def sources(self) -> list[Path]:
        """Every C file of the package (one per agent, the network and status files)."""
        return sorted(self.dir.glob("*.c"))

    def agent_source(self, agent: str) -> Path:
        return self.dir / f"{self.prefix}_{agent}.c"

    @property
    def flags(self) -> list[str]:
        return WARNINGS + (["-Wdouble-promotion"] if self.precision == "float" else [])


def make_package(tmp: Path, plant: str, order: int | None, precision: str,
                 u_max: float | tuple[float, float] | None = None) -> Package:
    """Generate specs/<plant>.yaml (optionally with an actuator limit u_max) into ``tmp``.

    ``plant`` may also be a path to a spec file (the law families' specs). ``u_max`` is the
    global limit, or (global, agent1's own) for a spec whose first agent is ``{name: agent1, ...}``."""
    spec_path = Path(plant) if plant.endswith(".yaml") else SPECS / f"{plant}.yaml"
    plant = spec_path.stem
    out = tmp / (f"{plant}_{order or 'spec'}_{precision}" + ("" if u_max is None else "_umax"))
    if u_max is not None:
        text = spec_path.read_text()
        assert "\nu_max:" not in text
        spec_path = tmp / f"{plant}_umax.yaml"
        own = None
        if isinstance(u_max, tuple):
            u_max, own = u_max
            assert "{name: agent1," in text
            text = text.replace("{name: agent1,", f"{{name: agent1, u_max: {own!r},", 1)
        spec_path.write_text(text.replace("\nagents:", f"\nu_max: {u_max!r}\nagents:", 1))
    generate(spec_path, order=order, out=out, precision=precision, compile_check=False)
    design = load_spec(spec_path).at_order(order)
    return Package(dir=out, prefix=design.name, precision=precision, design=design,
                   law=derive(design))


def cc() -> str | None:
    return shutil.which("cc") or shutil.which("gcc")


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    """Run a tool; on failure the assertion shows its whole output."""
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} -> {r.returncode}\n{r.stdout}\n{r.stderr}"
    return r


def _chi_macros(pkg: Package) -> list[str]:
    """H_CHI(state) and H_CHI_DOT(control_out): the members, or for a law without a Nussbaum
    gain (no chi in the C) a slot that reads 0 and swallows writes."""
    if pkg.law.agents[0].has_chi:
        return ["#define H_CHI(s) ((s).chi)", "#define H_CHI_DOT(o) ((o).chi_dot)"]
    return ["static real *h_chi_slot(void) { static real v; v = 0; return &v; }",
            "#define H_CHI(s) (*h_chi_slot())", "#define H_CHI_DOT(o) (*h_chi_slot())"]


def _w_macros(pkg: Package) -> list[str]:
    """H_W(s) and H_W_DOT(o): a law's own states w[H_NW] and their derivative; for a law without
    them (no w in the C) one slot that reads 0 and swallows writes."""
    if pkg.law.agents[0].nw:
        P = pkg.prefix.upper()
        return [f"#define H_NW {P}_NW", "#define H_W(s) ((s).w)", "#define H_W_DOT(o) ((o).w_dot)"]
    return ["#define H_NW 1", "static real *h_w_slot(void) { static real v[1]; v[0] = 0; return v; }",
            "#define H_W(s) (h_w_slot())", "#define H_W_DOT(o) (h_w_slot())"]


def harness_config(pkg: Package) -> str:
    """harness_config.h for tests/c/fuzz_harness.c: types, sizes, constants, the agent table."""
    p, P = pkg.prefix, pkg.prefix.upper()
    d = pkg.design
    is_float = pkg.precision == "float"
    lines = [f'#include "{p}.h"',
             f"typedef {p}_real real;",
             f"typedef {p}_status status_t;",
             f"typedef {p}_state state_t;",
             f"typedef {p}_filter_out filter_out_t;",
             f"typedef {p}_control_out control_out_t;",
             f"#define H_N {P}_N", f"#define H_N_AGENTS {P}_N_AGENTS", f"#define H_D_MAX {P}_D_MAX",
             f"#define H_ALPHA_LEN {P}_ALPHA_LEN", f"#define H_Y_NBR_MAX {P}_Y_NBR_MAX",
             f"#define H_OK {P}_OK", f"#define H_PERF {P}_PERFORMANCE_VIOLATED",
             f"#define H_NFI {P}_NONFINITE_INPUT", f"#define H_NFO {P}_NONFINITE_OUTPUT",
             f"#define H_HUGE ((real){'1e38' if is_float else '1e300'})",
             f"#define H_DENORMAL ((real){'1e-40' if is_float else '4.9406564584124654e-324'})",
             f"#define H_NEXTAFTER {'nextafterf' if is_float else 'nextafter'}",
             f"#define H_BETA_P0 {d.beta2.p0!r}", f"#define H_BETA_PINF {d.beta2.pinf!r}",
             f"#define H_IOTA {float(d.iota)!r}", f"#define H_RHO_PINF {d.rho.pinf!r}",
             # an agent's own limit (h_agents[i].u_max) is checked per agent; with any limit the
             # control result has u_command, the law's u before it
             f"#define H_HAS_U_COMMAND {int(d.has_u_max)}",
             "#define H_U_COMMAND(o) ((o).u_command)" if d.has_u_max else "#define H_U_COMMAND(o) ((o).u)",
             f"#define H_NETWORK {p}_network_eval",
             *_chi_macros(pkg),
             *_w_macros(pkg),
             f"#define H_HAS_FUNNEL {int(families.get(d.law).has_funnel)}",
             f"#define H_LATER_FUNNELS {int(families.get(d.law).recursion == 'low-complexity')}",
             "typedef struct {",
             "    const char *name;",
             "    status_t (*filter)(real, const real *, const real *, filter_out_t *);",
             "    status_t (*control)(real, const real *, const state_t *, const filter_out_t *, control_out_t *);",
             "    status_t (*step)(real, real, const real *, const real *, state_t *, control_out_t *);",
             "    int d;",
             "    int y_nbr_len;",
             "    int unit_unpinned;   /* b = 0 and in-weights summing to exactly 1 */",
             "    int pinned;          /* b > 0: hears the leader */",
             "    int limited;         /* the agent has an actuator limit */",
             "    real u_max;          /* its limit (0 without one) */",
             "} h_agent;",
             "static const h_agent h_agents[H_N_AGENTS] = {"]
    rows = []
    for a in pkg.law.agents:
        A = f"{P}_{a.name.upper()}"
        unit = int(a.b == 0 and len(a.weights) > 0 and sum(a.weights) == 1.0)
        lim = d.u_max_of(a.index)
        rows.append(f'    {{"{a.name}", {p}_{a.name}_filter, {p}_{a.name}_control, {p}_{a.name}_step, '
                    f"{A}_D, {A}_Y_NBR_LEN, {unit}, {int(a.b > 0)}, {int(lim is not None)}, "
                    f"{A}_U_MAX}}" if lim is not None else
                    f'    {{"{a.name}", {p}_{a.name}_filter, {p}_{a.name}_control, {p}_{a.name}_step, '
                    f"{A}_D, {A}_Y_NBR_LEN, {unit}, {int(a.b > 0)}, 0, 0}}")
    lines.append(",\n".join(rows))
    lines.append("};")
    # The leader's y0^(m)(t), m = 0..n-1, at a few times, so that the harness can put a
    # pinned agent's filter states near the leader (inside the filter funnel).
    times, y0 = leader_table(pkg.design)
    lines.append(f"#define H_LEADER_K {len(times)}")
    lines.append("static const double h_leader_t[H_LEADER_K] = {" + ", ".join(map(repr, times)) + "};")
    lines.append("static const double h_leader[H_LEADER_K][H_N] = {"
                 + ", ".join("{" + ", ".join(map(repr, row)) + "}" for row in y0) + "};")
    return "\n".join(lines) + "\n"


def leader_table(design, count: int = 32, t_max: float = 8.0):
    """(times, y0^(0..n-1) at each time) from the derivation's own leader derivatives."""
    import casadi as ca

    from synth.law.backstepping import leader_derivatives_casadi
    t = ca.SX.sym("t")
    f = ca.Function("y0", [t], [ca.vertcat(*leader_derivatives_casadi(t, design.y0, design.n))])
    times = [t_max * k / count for k in range(count)]
    return times, [[float(v) for v in np.array(f(tk)).ravel()] for tk in times]


def build_harness(pkg: Package, work: Path, harness: str, extra: list[str],
                  config: str | None = None) -> Path:
    """Compile tests/c/<harness> with the package's C into ``work``; returns the executable."""
    work.mkdir(parents=True, exist_ok=True)
    (work / "harness_config.h").write_text(config if config is not None else harness_config(pkg))
    exe = work / harness.removesuffix(".c")
    run([cc(), *pkg.flags, *extra, f"-I{work}", f"-I{pkg.dir}", str(C_DIR / harness),
         *map(str, pkg.sources), "-o", str(exe), "-lm"])
    return exe
