"""The generated C is safe to link into firmware (issue 3, sections 2 and 8).

* tests/c/fuzz_harness.c, linked with the generated sources of specs/paper.yaml and of
  specs/bench_chain.yaml at n = 3 (double and float), runs clean under AddressSanitizer and
  UndefinedBehaviorSanitizer with -fno-sanitize-recover=all, while it fuzzes filter,
  control, step and the network evaluation with random and adversarial inputs (NaN, +-Inf,
  huge, -0.0, denormals, |zeta| exactly 1 and just inside) and checks that no NaN or Inf
  comes out, that every status is the right one, and that u = 0 and the state is unchanged
  on every non-OK status (see the harness's header comment).
* Everything compiles with -std=c99 -Wall -Wextra -Werror -pedantic (and
  -Wdouble-promotion for float).
* ``nm``: the objects need nothing beyond libm (no malloc, free or printf), export only the
  documented API, and hold no writable static data (reentrancy); each agent's object
  links alone.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from c_harness import LIBM, SANITIZE, Package, build_harness, cc, make_package, run

from synth import families

CASES = [("paper", None, "double", None), ("paper", None, "float", None),
         ("bench_chain", 3, "double", None), ("bench_chain", 3, "float", None),
         ("paper", None, "float", 0.5),       # with an actuator limit |u| <= u_max
         ("paper", None, "double", (0.5, 0.25)),     # and agent1 with its own, tighter one
         # the other tracking-law families, on the 3-agent n = 3 cycle with known gains
         ("family:tuning-functions", None, "double", None), ("family:nussbaum", None, "double", None),
         ("family:ppc-known-gain", None, "double", None), ("family:tuning-functions", None, "float", 0.5),
         ("family:low-complexity", None, "double", None), ("family:command-filtered", None, "double", None),
         ("family:command-filtered", None, "float", 0.5)]
FAMILY_SPEC = Path(__file__).resolve().parent / "data" / "families_n3.yaml"
ITERATIONS = 4000

pytestmark = pytest.mark.skipif(cc() is None, reason="no C compiler (cc/gcc) on PATH")


@pytest.fixture(scope="module", params=CASES,
                ids=lambda c: f"{c[0]}-n{c[1] or 'spec'}-{c[2]}" + ("-umax" if c[3] else ""))
def package(request, tmp_path_factory) -> Package:
    plant, order, precision, u_max = request.param
    tmp = tmp_path_factory.mktemp("pkg")
    if plant.startswith("family:"):
        family = plant.split(":", 1)[1]
        spec = tmp / f"fam3_{family.replace('-', '_')}.yaml"
        spec.write_text(FAMILY_SPEC.read_text().replace("law: tuning-functions", f"law: {family}", 1))
        plant = str(spec)
    return make_package(tmp, plant, order, precision, u_max=u_max)


def _sanitizers_work(tmp_path) -> bool:
    src = tmp_path / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    r = subprocess.run([cc(), *SANITIZE, str(src), "-o", str(tmp_path / "probe")],
                       capture_output=True, text=True)
    return r.returncode == 0 and subprocess.run([str(tmp_path / "probe")]).returncode == 0


def _counts(stdout: str) -> dict[str, list[int]]:
    out = {}
    for line in stdout.splitlines():
        m = re.fullmatch(r"count (\w+) (\d+) (\d+) (\d+) (\d+)", line.strip())
        if m:
            out[m.group(1)] = [int(m.group(i)) for i in range(2, 6)]
    return out


# The whole contract is enforced: the harness's switches (H_FUZZ_FILTER_DIAG,
# H_STEP_INPUTS_FIRST, H_STEP_OVERFLOW_IS_OUTPUT) keep their default 1. They isolated the
# bugs B2-B4 of the generated C, which are fixed.
@pytest.mark.slow
def test_fuzz_under_sanitizers(package, tmp_path):
    if not _sanitizers_work(tmp_path):
        pytest.skip("this compiler cannot build and run -fsanitize=address,undefined programs")
    exe = build_harness(package, tmp_path / "asan", "fuzz_harness.c", [*SANITIZE, "-O1", "-g"])
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1", "PATH": "/usr/bin:/bin"}
    r = subprocess.run([str(exe), "20240611", str(ITERATIONS)], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, f"harness failed ({r.returncode}):\n{r.stdout}\n{r.stderr[-6000:]}"
    assert "runtime error" not in r.stderr and "Sanitizer" not in r.stderr, r.stderr
    counts = _counts(r.stdout)
    assert set(counts) == {"filter", "control", "step", "network"}, r.stdout
    ok, perf, nfi, nfo = counts["control"]
    # The fuzzer reached every branch of the control's status logic; a law whose first error
    # is x_1 - yhat (no tracking funnel) never reports PERFORMANCE_VIOLATED from control.
    funnel = families.get(package.design.law).has_funnel
    assert ok > ITERATIONS // 10 and nfi > ITERATIONS // 20, counts
    assert perf > ITERATIONS // 20 if funnel else perf == 0, counts
    # The low-complexity law cannot overflow from finite inputs inside its funnels (logs of
    # (1+xi)/(1-xi) with |xi| < 1, times c): it has no NONFINITE_OUTPUT to reach.
    if families.get(package.design.law).recursion != "low-complexity":
        assert nfo > 0, f"no input drove control to NONFINITE_OUTPUT: {counts}"
    for entry in ("filter", "step"):
        assert counts[entry][0] > 0 and counts[entry][1] > 0 and counts[entry][2] > 0, counts


def test_harness_detects_a_broken_contract(package, tmp_path):
    """The harness is not vacuous: a control that lets NaN through is caught."""
    law = package.law.agents[0]
    p = package.prefix
    shim = tmp_path / "broken"
    shim.mkdir()
    # Wrap agent 0's control so that it returns OK with a NaN u on every call.
    from c_harness import harness_config
    config = harness_config(package).replace(
        f"{p}_{law.name}_control,", "h_broken_control,", 1)
    config = config.replace("static const h_agent h_agents", f"""
static status_t h_broken_control(real t, const real *x, const state_t *s, const filter_out_t *f,
                                 control_out_t *o)
{{
    status_t status = {p}_{law.name}_control(t, x, s, f, o);
    (void)status;
    o->u = (real)NAN;
    return H_OK;
}}
static const h_agent h_agents""", 1)
    exe = build_harness(package, shim, "fuzz_harness.c", ["-O1"], config=config)
    r = subprocess.run([str(exe), "1", "200"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "FAIL" in r.stderr and "control" in r.stderr, r.stderr


def _nm(obj, *flags) -> list[tuple[str, str]]:
    out = run(["nm", *flags, str(obj)]).stdout
    rows = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2:
            rows.append((parts[-2], parts[-1]))
    return rows


@pytest.mark.skipif(shutil.which("nm") is None or shutil.which("objdump") is None,
                    reason="nm/objdump (binutils) not on PATH")
@pytest.mark.parametrize("opt", ["-O0", "-O2"])
def test_nm_only_libm_and_the_documented_api(package, tmp_path, opt):
    """Each agent's object needs nothing but libm (a node links it alone) and exports that
    agent's entry points (filter, control, step and the event trigger); the network file needs
    the agents' entry points only."""
    p = package.prefix
    objects, undefined, exported = [], set(), set()
    for src in package.sources:
        obj = tmp_path / (src.stem + ".o")
        run([cc(), *package.flags, opt, "-c", str(src), "-o", str(obj)])
        objects.append(obj)
        mine = {name for kind, name in _nm(obj, "-g", "--defined-only")}
        needs = {name for kind, name in _nm(obj, "-u")}
        agent = next((a for a in package.law.agents if src == package.agent_source(a.name)), None)
        if agent is not None:
            assert mine == {f"{p}_{agent.name}_{e}" for e in ("filter", "control", "step", "trigger")}, (src, mine)
            assert needs <= LIBM, f"{src.name} needs more than libm: {sorted(needs - LIBM)}"
        exported |= mine
        undefined |= needs
    undefined -= exported
    assert undefined <= LIBM, f"undefined symbols beyond libm: {sorted(undefined - LIBM)}"
    assert not undefined & {"malloc", "calloc", "realloc", "free", "printf", "puts", "abort"}
    api = {f"{p}_status_name", f"{p}_network_eval"} | {
        f"{p}_{a.name}_{entry}" for a in package.law.agents for entry in ("filter", "control", "step", "trigger")}
    assert exported == api, f"exported symbols differ from the API: {sorted(exported ^ api)}"
    # Reentrancy: no writable static data. Symbols in .data or .bss (or common) would be;
    # .rodata and .data.rel.ro (const tables of function pointers in PIE code) are read-only.
    writable = []
    dump = "\n".join(run(["objdump", "-t", str(obj)]).stdout for obj in objects)
    for line in dump.splitlines():
        parts = line.split()
        if len(parts) >= 6 and "O" in parts[1:-3]:
            section = parts[-3]
            if section in (".data", ".bss", "*COM*") or (
                    section.startswith((".data.", ".bss.")) and not section.startswith(".data.rel.ro")):
                writable.append((section, parts[-1]))
    assert not writable, f"mutable static state: {writable}"
