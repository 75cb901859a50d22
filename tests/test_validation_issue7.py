"""Issue 7, items 2, 5, 6 and 14: validation that must refuse (exit 2, field and line named) or stay fast.

Every bad spec is specs/paper.yaml (or bench_chain.yaml) with one field changed; each test
failed on f97eab3 (a wrong acceptance, a hang, a compiler dump or an unhelpful message).
"""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from synth.errors import SpecError
from synth.spec import expr as ex
from synth.spec import probe
from synth.spec.model import load_spec, loads_spec

SPECS = Path(__file__).resolve().parent.parent / "specs"
PAPER_TEXT = (SPECS / "paper.yaml").read_text()
PAPER = yaml.safe_load(PAPER_TEXT)
BENCH = yaml.safe_load((SPECS / "bench_chain.yaml").read_text())


def spec_with(base: dict, **changes) -> str:
    data = copy.deepcopy(base)
    for key, value in changes.items():
        data[key] = value
    return yaml.safe_dump(data, sort_keys=False)


def refused(text: str, field: str, *needles: str, order: int | None = None) -> SpecError:
    # The needles name the check that refused, and the probes' budgets are sizes (operations),
    # not seconds: no wall time is asserted (a loaded machine outlasts any bound).
    with pytest.raises(SpecError) as info:
        loads_spec(text, "spec.yaml").at_order(order)
    msg = str(info.value)
    assert f"field '{field}'" in msg, msg
    assert "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    return info.value


def line_of(text: str, prefix: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if ln.lstrip().startswith(prefix))


# ----------------------------------------------------------------------------- item 2: constant inf / NaN

@pytest.mark.parametrize("phi2", ["1/(x2-x2)", "log(x1-x1)", "x1*(1/(x2-x2))", "sqrt(x1-x1-1)", "(x2-x2)**-1"])
def test_regressor_folding_to_inf_or_nan_is_refused(phi2):
    data = copy.deepcopy(PAPER)
    data["agents"][0]["phi"][2] = [phi2]
    text = yaml.safe_dump(data, sort_keys=False)
    err = refused(text, "agents[0] (agent1).phi.2[0]", "simplifies to the constant")
    assert err.line is not None


@pytest.mark.parametrize("field, value", [("nussbaum", "1/(chi-chi)"), ("nussbaum", "chi**2*cos(chi) + log(chi-chi)"),
                                          ("leader", "sin(t) + 1/(t-t)"), ("leader", "log(t-t)")])
def test_nussbaum_and_leader_folding_to_inf_are_refused_with_line(field, value):
    text = spec_with(PAPER, **{field: value})
    err = refused(text, field, "simplifies to the constant")
    assert err.line == line_of(text, f"{field}:")


def test_simulation_gain_folding_to_nan_is_refused():
    data = copy.deepcopy(PAPER)
    data["simulation"]["cases"]["case1"]["agent1"] = "-0.5 + sqrt(x1 - x1 - 2)"
    refused(yaml.safe_dump(data, sort_keys=False), "simulation.cases.case1.agent1", "the constant nan")


def test_generic_regressor_folding_at_one_step_is_refused():
    # k - 2 is 0 only at step 2: the parse-time check (k symbolic) cannot see it.
    data = copy.deepcopy(BENCH)
    data["agents"][0]["phi"]["k"] = ["x[k]/(k-2)"] + data["agents"][0]["phi"]["k"][1:]
    text = yaml.safe_dump(data, sort_keys=False)
    refused(text, "agents[0] (chain).phi.k[0]", "at step k = 2", "the constant inf", order=3)


def test_zero_times_a_folded_inf_is_harmless():
    # CasADi drops 0*x, inf included: no constant reaches the code, so this stays accepted.
    data = copy.deepcopy(PAPER)
    data["agents"][0]["phi"][2] = ["x2 + 0*log(x1-x1)"]
    loads_spec(yaml.safe_dump(data, sort_keys=False)).at_order()


# ----------------------------------------------------------------------------- item 5: bounded probes

def test_leader_that_overflows_at_zero_is_refused_fast():
    text = spec_with(PAPER, leader="exp(exp(exp(exp(exp(exp(t))))))")
    err = refused(text, "leader", "y0(0)", "not a finite real number")
    assert err.line == line_of(text, "leader:")


def test_leader_whose_derivatives_explode_is_refused_within_the_budget():
    leader = "tan(" * 20 + "t" + ")" * 20
    text = spec_with(BENCH, leader=leader)
    refused(text, "leader", "grow too large", f"{probe.MAX_LEADER_NODES:,}", "order n = 12", order=12)


def test_the_same_leader_at_a_low_order_is_fine():
    leader = "tan(" * 20 + "t" + ")" * 20
    loads_spec(spec_with(BENCH, leader=leader)).at_order(3)


def test_cli_exits_2_on_the_hanging_leader(tmp_path):
    spec = tmp_path / "hang.yaml"
    spec.write_text(spec_with(PAPER, leader="exp(exp(exp(exp(exp(exp(t))))))"))
    out = subprocess.run([str(Path(sys.executable).parent / "synth"), "--plant", str(spec), "--out", str(tmp_path / "o")],  # noqa: E501
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out
    assert "field 'leader'" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()


def test_leader_values_match_the_exact_derivatives():
    y0 = ex.parse("sin(t)*exp(-t) + t**3", allowed=lambda s: s == "t").tree
    # d^m/dt^m at 0: sin(t)e^-t -> 0, 1, -2, 2, 0; t**3 -> 0, 0, 0, 6, 0
    assert probe.leader_at_zero(y0, 5) == pytest.approx([0, 1, -2, 8, 0], abs=1e-12)


# ----------------------------------------------------------------------------- item 6: Nussbaum property

@pytest.mark.parametrize("N", ["chi**2", "cos(chi)+2", "exp(chi)", "chi", "cos(chi)", "0", "chi*sin(chi) + 2*chi",
                               "exp(chi)*sin(chi)", "-chi**4"])
def test_non_nussbaum_functions_are_refused(N):
    text = spec_with(PAPER, nussbaum=N)
    err = refused(text, "nussbaum", "not a Nussbaum function", "Lemma 4")
    assert err.line == line_of(text, "nussbaum:")


@pytest.mark.parametrize("N", ["exp(chi**2)*sin(pi*chi/2)", "exp(chi**2)*cos(pi*chi/2)", "chi**2*cos(chi)",
                               "chi*sin(chi)", "chi**2*sin(chi)", "-chi**2*cos(chi)", "0.001*chi**2*cos(chi)"])
def test_usual_nussbaum_families_are_accepted(N):
    loads_spec(spec_with(PAPER, nussbaum=N)).at_order()


@pytest.mark.parametrize("N, needle", [("1/chi", "not finite at chi = 0"), ("log(chi)", "not finite at chi = 0"),
                                       ("chi**2*cos(chi)*sqrt(100 - chi**2)", "not finite at chi = 10"),
                                       ("exp(exp(chi**2))", "overflows double precision")])
def test_nussbaum_undefined_somewhere_is_refused(N, needle):
    refused(spec_with(PAPER, nussbaum=N), "nussbaum", needle)


# ----------------------------------------------------------------------------- item 14: messages

def test_indentation_error_says_indentation_and_shows_the_line():
    bad = PAPER_TEXT.replace("  beta2: {p0: 2.4", " beta2: {p0: 2.4")
    with pytest.raises(SpecError) as info:
        loads_spec(bad)
    msg = str(info.value)
    assert "indentation" in msg and "block end" not in msg, msg
    assert "reads ' beta2: {p0: 2.4" in msg
    assert info.value.line == line_of(bad, "beta2:")


def test_over_indented_key_says_indentation():
    bad = PAPER_TEXT.replace("order: 2", "  order: 2")
    with pytest.raises(SpecError, match="indentation.*reads '  order: 2'"):
        loads_spec(bad)


def test_tab_indentation_says_spaces():
    bad = PAPER_TEXT.replace("  iota: 1", "\tiota: 1")
    with pytest.raises(SpecError, match="tab in the indentation"):
        loads_spec(bad)


def test_caret_says_use_double_star():
    data = copy.deepcopy(PAPER)
    data["agents"][0]["phi"][2] = ["x1^2"]
    refused(yaml.safe_dump(data, sort_keys=False), "agents[0] (agent1).phi.2[0]", "use ** for powers")


def test_strict_feedback_message_never_says_x1_dot_dot_x1():
    data = copy.deepcopy(PAPER)
    data["agents"][0]["phi"][1] = ["x2"]
    err = refused(yaml.safe_dump(data, sort_keys=False), "agents[0] (agent1).phi.1", "depend on x1 only")
    assert "x1..x1" not in str(err)


@pytest.mark.parametrize("value, reads", [("1:20", "80"), ("-1:30.5", "-90.5"), ("010", "8")])
def test_yaml11_numbers_are_refused(value, reads):
    bad = PAPER_TEXT.replace("horizon: 20", f"horizon: {value}")
    with pytest.raises(SpecError) as info:
        loads_spec(bad)
    msg = str(info.value)
    assert f"reads as {reads}" in msg and "YAML 1.2" in msg and "quote" in msg, msg
    assert info.value.line == line_of(bad, "horizon:")


def test_quoted_or_plain_decimal_numbers_still_load():
    text = PAPER_TEXT.replace("description: Four", "description: '1:20'\nx_: Four", 1)
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("x_:")).replace("horizon: 20", "horizon: 0.5")
    assert loads_spec(text).at_order().simulation.horizon == 0.5
    assert load_spec(SPECS / "paper.yaml").at_order().simulation.horizon == 20
