"""Every validation case of the plant spec (issue 2, section 3) has a test here.

Each bad spec is the YAML of a shipped spec with exactly one field changed, dumped
with ``yaml.safe_dump`` into ``tmp_path``. Every test asserts a :class:`SpecError`
whose message names the file and the field, carries the YAML line where the field
has one (found independently with ``yaml.compose``), and says what to change.
"""

from __future__ import annotations

import copy
import importlib
import math
import re
from pathlib import Path

import pytest
import yaml

import synth
from synth.errors import ExpressionError, SpecError
from synth.spec.model import load_spec, loads_spec

derive_mod = importlib.import_module("synth.law.backstepping")    # the module; synth.derive is the function

SPECS = Path(__file__).resolve().parent.parent / "specs"
PAPER = yaml.safe_load((SPECS / "paper.yaml").read_text())
BENCH = yaml.safe_load((SPECS / "bench_chain.yaml").read_text())


# ----------------------------------------------------------------------------- helpers

@pytest.fixture
def paper() -> dict:
    return copy.deepcopy(PAPER)


@pytest.fixture
def bench() -> dict:
    return copy.deepcopy(BENCH)


@pytest.fixture
def write(tmp_path):
    """Dump a dict (or write text/bytes) to tmp_path/spec.yaml and return the path."""
    def _write(data, name: str = "spec.yaml") -> Path:
        p = tmp_path / name
        if isinstance(data, bytes):
            p.write_bytes(data)
        elif isinstance(data, str):
            p.write_text(data)
        else:
            p.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=False))
        return p
    return _write


def yaml_line(path: Path, *keys) -> int:
    """1-based line of the node at ``keys`` (mapping keys / list indices), via PyYAML's composer."""
    node = yaml.compose(path.read_text())
    mark = node.start_mark
    for key in keys:
        if isinstance(node, yaml.SequenceNode):
            node = node.value[key]
            mark = node.start_mark
            continue
        for k_node, v_node in node.value:
            if k_node.value == str(key):
                mark, node = k_node.start_mark, v_node
                break
        else:
            raise KeyError(key)
    return mark.line + 1


def expect(path: Path, field: str, *needles: str, line: int | None | str = "any", order=None,
           resolve: bool = True) -> SpecError:
    """Load ``path`` (and fix the order); assert a SpecError naming file, field, line and hints."""
    with pytest.raises(SpecError) as info:
        spec = load_spec(path)
        if resolve:
            spec.at_order(order)
    err = info.value
    msg = str(err)
    assert str(path) in msg, msg
    assert err.path == str(path)
    assert f"field '{field}'" in msg, msg
    assert err.field == field
    if line != "any":
        assert err.line == line, (err.line, line, msg)
        if line is not None:
            assert f"{path}:{line}" in msg
    for needle in needles:
        assert re.search(needle, msg), (needle, msg)
    return err


# ----------------------------------------------------------------------------- the shipped specs

def test_paper_spec_loads():
    design = load_spec(SPECS / "paper.yaml").at_order()
    assert design.n == 2 and design.N == 4 and design.name == "paper"
    assert [a.name for a in design.agents] == ["agent1", "agent2", "agent3", "agent4"]
    # The topology of docs/paper-corrections.md: 1 and 2 hear 3, 4 hears 2, 3 is pinned.
    assert [a.neighbors for a in design.agents] == [((2, 1.0),), ((2, 1.0),), (), ((1, 1.0),)]
    assert [a.b for a in design.agents] == [0.0, 0.0, 1.0, 0.0]
    assert [a.c for a in design.agents] == [(1, 1), (2, 2), (1.5, 1.5), (1.2, 1.2)]
    assert [a.gamma for a in design.agents] == [((0.5,),), ((0.1,),), ((2.0,),), ((0.5,),)]
    assert (design.rho.p0, design.rho.pinf, design.beta2.p0, design.beta2.pinf) == (2, 0.03, 2.4, 0.03)
    assert (design.iota, design.lam) == (1, 2)
    assert [c.name for c in design.simulation.cases] == ["case1", "case2"]
    assert load_spec(SPECS / "paper.yaml").at_order(2) == design


@pytest.mark.parametrize("n", range(1, 9))
def test_bench_chain_loads_at_every_order(n):
    spec = load_spec(SPECS / "bench_chain.yaml")
    assert spec.order is None
    design = spec.at_order(n)
    (agent,) = design.agents
    assert design.n == n and agent.d == 2 and agent.c == (1.0,) * n
    assert len(agent.phi) == n and all(len(row) == 2 for row in agent.phi)
    assert agent.phi_source[0] == ("sin(x1)", "x1**2")
    # the generic entry resolves x[k] to the state of step k
    from synth.spec.expr import free_symbols
    for k, row in enumerate(agent.phi[1:], start=2):
        assert free_symbols(row[0]) == {f"x{k}", "x1"} and free_symbols(row[1]) == {f"x{k}"}


# ----------------------------------------------------------------------------- expressions

@pytest.mark.parametrize("entry, needle", [
    ("sin(y1)", r"unknown symbol 'y1'; this field may use x1 only"),
    ("sinc(x1)", r"unknown function 'sinc'; allowed: abs, .*sin"),
    ("t*x1", r"unknown symbol 't'"),
    ("x0", r"unknown symbol 'x0'"),
])
def test_unknown_symbol_or_function_in_regressor(paper, write, entry, needle):
    paper["agents"][0]["phi"][1] = [entry]
    p = write(paper)
    err = expect(p, "agents[0] (agent1).phi.1[0]", needle, line=yaml_line(p, "agents", 0, "phi", 1, 0))
    assert isinstance(err, ExpressionError)


@pytest.mark.parametrize("field, value, needle", [
    ("leader", "sin(x1)", r"unknown symbol 'x1'; this field may use the time t"),
    ("leader", "foo(t)", r"unknown function 'foo'"),
    ("nussbaum", "exp(t**2)", r"unknown symbol 't'; this field may use chi"),
])
def test_unknown_symbol_in_leader_and_nussbaum(paper, write, field, value, needle):
    paper[field] = value
    p = write(paper)
    expect(p, field, needle, line=yaml_line(p, field), resolve=False)


def test_unknown_symbol_in_simulation_gain(paper, write):
    paper["simulation"]["cases"]["case2"]["agent3"] = "1 + x3"        # n = 2: no x3
    p = write(paper)
    expect(p, "simulation.cases.case2.agent3", r"unknown symbol 'x3'; this field may use x1\.\.x2 and t",
           line=yaml_line(p, "simulation", "cases", "case2", "agent3"))


def test_checks_that_need_the_order_run_before_the_derivation(paper, write, monkeypatch):
    """synth.derive() validates the whole design (here: an initial funnel) before deriving anything."""
    calls = []
    monkeypatch.setattr(derive_mod, "tracking_law", lambda *a, **k: calls.append(a))
    paper["simulation"]["agents"]["agent1"]["yhat0"] = [3, 0.6]
    spec = load_spec(write(paper))             # loads: the funnel check needs n
    with pytest.raises(SpecError, match="agent1 starts outside the filter funnel"):
        synth.derive(spec)
    assert calls == []


# ----------------------------------------------------------------------------- strict feedback

def test_fixed_regressor_uses_later_state(paper, write):
    paper["agents"][1]["phi"][1] = ["sin(x1) + x2"]
    p = write(paper)
    expect(p, "agents[1] (agent2).phi.1", r"phi_1 uses x2", r"depend on x1 only", r"move that term to a later step",
           line=yaml_line(p, "agents", 1, "phi", 1), resolve=False)


def test_fixed_regressor_uses_state_beyond_order(paper, write):
    paper["agents"][2]["phi"][2] = ["x1*x3"]
    p = write(paper)
    expect(p, "agents[2] (agent3).phi.2", r"phi_2 uses x3", line=yaml_line(p, "agents", 2, "phi", 2),
           resolve=False)


def test_generic_regressor_uses_next_state(bench, write):
    bench["agents"][0]["phi"]["k"] = ["x[k]*x1", "x[k+1]**2"]
    p = write(bench)
    # refused at load time, before any order is chosen
    expect(p, "agents[0] (chain).phi.k", r"uses x\[k\+1\], a state after x\[k\]", r"x1\.\.x\[k\] only",
           line=yaml_line(p, "agents", 0, "phi", "k"), resolve=False)


def test_generic_regressor_uses_fixed_later_state(bench, write):
    bench["agents"][0]["phi"]["k"] = ["x[k]*x3", "x[k]**2"]       # serves k = 2, which may not use x3
    p = write(bench)
    expect(p, "agents[0] (chain).phi.k", r"serves step 2 and uses x3", r"phi_2 depend on x1\.\.x2 only",
           r"list phi_2 explicitly", line=yaml_line(p, "agents", 0, "phi", "k"), resolve=False)


def test_generic_regressor_with_fixed_later_state_is_fine_once_early_steps_are_listed(bench, write):
    bench["agents"][0]["phi"]["k"] = ["x[k]*x3", "x[k]**2"]
    bench["agents"][0]["phi"][2] = ["x2*x1", "x2**2"]
    design = load_spec(write(bench)).at_order(4)
    assert design.agents[0].phi_source[2] == ("x[k]*x3", "x[k]**2")


def test_generic_regressor_reaches_below_x1(bench, write):
    del bench["agents"][0]["phi"][1]
    bench["agents"][0]["phi"]["k"] = ["x[k-1]", "x[k]**2"]        # at k = 1 this is x0
    p = write(bench)
    expect(p, "agents[0] (chain).phi.k", r"x\[k-1\], which at step k = 1 is x0, a state below x1",
           r"list phi_1 explicitly", line=yaml_line(p, "agents", 0, "phi", "k"), resolve=False)


def test_generic_regressor_in_fixed_order_spec(paper, write):
    paper["agents"][0]["phi"] = {1: ["sin(x1)"], "k": ["x[k+1]"]}
    p = write(paper)
    expect(p, "agents[0] (agent1).phi.k", r"x\[k\+1\]", line=yaml_line(p, "agents", 0, "phi", "k"),
           resolve=False)


# ----------------------------------------------------------------------------- graph (Assumption 1)

def test_agent_without_path_from_leader(paper, write):
    paper["graph"]["edges"] = [e for e in paper["graph"]["edges"] if e["to"] != "agent4"]
    p = write(paper)
    expect(p, "graph", r"agent agent4 has no directed path from the leader", r"Assumption 1",
           r"add edges that reach them or pin them in graph.leader", line=yaml_line(p, "graph"), resolve=False)


def test_several_agents_without_path_from_leader_are_all_named(paper, write):
    # Pin agent4 instead of agent3: agent4 hears nobody else, agents 1-3 are cut off.
    paper["graph"]["leader"] = {"agent4": 1}
    p = write(paper)
    err = expect(p, "graph", r"agents agent1, agent2, agent3 have no directed path", resolve=False)
    assert "agent4" not in err.reason


def test_edge_direction_matters(paper, write):
    # agent2 -> agent4 reversed: agent4 now only talks, nobody reaches it.
    for e in paper["graph"]["edges"]:
        if e["to"] == "agent4":
            e["from"], e["to"] = "agent4", "agent2"
    p = write(paper)
    expect(p, "graph", r"agent agent4 has no directed path", resolve=False)


def test_no_agent_hears_the_leader(paper, write):
    paper["graph"]["leader"] = {}
    p = write(paper)
    expect(p, "graph.leader", r"pin at least one agent", line=yaml_line(p, "graph", "leader"), resolve=False)


@pytest.mark.parametrize("edge, field, needle", [
    ({"from": "agent9", "to": "agent1"}, "graph.edges[3].from", r"'agent9' is not an agent name; known agents"),
    ({"from": "agent1", "to": "agent1"}, "graph.edges[3]", r"remove the self-loop"),
    ({"from": "agent3", "to": "agent1"}, "graph.edges[3]", r"duplicate edge"),
    ({"from": "agent1", "to": "agent2", "weight": -1}, "graph.edges[3].weight", r"must be positive"),
])
def test_bad_edges(paper, write, edge, field, needle):
    paper["graph"]["edges"].append(edge)
    p = write(paper)
    expect(p, field, needle, line=yaml_line(p, "graph", "edges", 3), resolve=False)


# ----------------------------------------------------------------------------- performance

@pytest.mark.parametrize("lam", [1, 0.5])
def test_lambda_not_above_iota(paper, write, lam):
    paper["performance"]["lambda"] = lam
    p = write(paper)
    expect(p, "performance.lambda", rf"lambda = {lam:g} must be larger than iota = 1", r"Proposition 1",
           r"raise lambda or lower iota", line=yaml_line(p, "performance", "lambda"), resolve=False)


@pytest.mark.parametrize("which", ["rho", "beta2"])
@pytest.mark.parametrize("p0", [0.03, 0.01])
def test_p0_not_above_pinf(paper, write, which, p0):
    paper["performance"][which]["p0"] = p0
    p = write(paper)
    expect(p, f"performance.{which}.p0", rf"p0 = {p0:g} must be larger than pinf = 0.03", r"raise p0 or lower pinf",
           line=yaml_line(p, "performance", which, "p0"), resolve=False)


@pytest.mark.parametrize("which", ["rho", "beta2"])
@pytest.mark.parametrize("pinf", [0, -0.1])
def test_pinf_not_positive(paper, write, which, pinf):
    paper["performance"][which]["pinf"] = pinf
    p = write(paper)
    expect(p, f"performance.{which}.pinf", rf"pinf = {pinf:g} must be positive", r"small positive limit",
           line=yaml_line(p, "performance", which, "pinf"), resolve=False)


@pytest.mark.parametrize("key", ["iota", "lambda"])
def test_rates_must_be_positive(paper, write, key):
    paper["performance"][key] = 0
    p = write(paper)
    expect(p, f"performance.{key}", r"must be positive", line=yaml_line(p, "performance", key), resolve=False)


# ----------------------------------------------------------------------------- initial funnels

def _zbar(z: float, zdot: float, lam: float = 2.0) -> float:
    """n = 2: zbar = z' + lambda z (eq. 4)."""
    return zdot + lam * z


def test_initial_zbar_outside_filter_funnel(paper, write):
    # agent1 hears agent3 (yhat0 = [0.4, 0.5]): z = 3 - 0.4, z' = 0.6 - 0.5.
    paper["simulation"]["agents"]["agent1"]["yhat0"] = [3, 0.6]
    expected = _zbar(3 - 0.4, 0.6 - 0.5)
    assert math.isclose(expected, 5.3)
    p = write(paper)
    err = expect(p, "simulation.agents.agent1.yhat0", r"agent agent1 starts outside the filter funnel",
                 r"\|zbar\(0\)\| = 5\.3 >= rho\.p0 = 2", r"Theorem 1", r"raise performance\.rho\.p0 above 5\.3",
                 line=yaml_line(p, "simulation", "agents", "agent1", "yhat0"))
    # The number is right: just above it the spec loads, at it the spec is refused.
    smallest = float(re.search(r"above ([0-9.e+-]+)", err.reason).group(1))
    assert math.isclose(smallest, expected, rel_tol=1e-6)
    paper["performance"]["rho"]["p0"] = smallest + 1e-6
    load_spec(write(paper, "ok.yaml")).at_order()
    paper["performance"]["rho"]["p0"] = smallest
    with pytest.raises(SpecError, match="agent1 starts outside the filter funnel"):
        load_spec(write(paper, "edge.yaml")).at_order()


def test_initial_zbar_of_pinned_agent_uses_leader_derivatives(paper, write):
    # agent3 is pinned: z = yhat - sin(0) = 1.5, z' = 0 - cos(0) = -1, zbar = 2 = rho.p0 exactly.
    paper["simulation"]["agents"]["agent3"]["yhat0"] = [1.5, 0]
    p = write(paper)
    expect(p, "simulation.agents.agent3.yhat0", r"agent agent3 starts outside the filter funnel",
           r"\|zbar\(0\)\| = 2 >= rho\.p0 = 2", r"above 2 ",
           line=yaml_line(p, "simulation", "agents", "agent3", "yhat0"))


def test_initial_zbar_through_a_neighbour(paper, write):
    # Moving agent2's filter moves agent4's zbar (agent4 hears agent2) but not agent2's own.
    paper["simulation"]["agents"]["agent2"]["yhat0"] = [0.6, 0.4 + 2.0]
    z4 = _zbar(0.2 - 0.6, 0.3 - 2.4)
    z2 = _zbar(0.6 - 0.4, 2.4 - 0.5)
    assert abs(z2) >= 2          # agent2 itself is also out; it is checked first
    p = write(paper)
    expect(p, "simulation.agents.agent2.yhat0", rf"\|zbar\(0\)\| = {abs(z2):.6g} ")
    paper["performance"]["rho"]["p0"] = abs(z2) + 0.01
    assert abs(z4) >= abs(z2) + 0.01
    expect(write(paper, "b.yaml"), "simulation.agents.agent4.yhat0", rf"agent agent4 .* = {abs(z4):.6g} ")


def test_initial_eps_outside_tracking_funnel(paper, write):
    paper["simulation"]["agents"]["agent2"]["x0"] = [3.1, 0.5]       # eps = 3.1 - 0.6 = 2.5
    p = write(paper)
    err = expect(p, "simulation.agents.agent2.x0", r"agent agent2 starts outside the tracking funnel",
                 r"\|eps\(0\)\| = \|x1\(0\) - yhat\(0\)\| = 2\.5 >= beta2\.p0 = 2\.4", r"Theorem 2",
                 r"raise performance\.beta2\.p0 above 2\.5",
                 line=yaml_line(p, "simulation", "agents", "agent2", "x0"))
    smallest = float(re.search(r"above ([0-9.e+-]+)", err.reason).group(1))
    assert smallest == pytest.approx(2.5)
    paper["performance"]["beta2"]["p0"] = smallest + 1e-9
    load_spec(write(paper, "ok.yaml")).at_order()


def test_initial_eps_on_the_boundary_is_refused(paper, write):
    paper["performance"]["beta2"]["p0"] = 1          # agent1: eps(0) = 2 - 1 = 1 exactly
    expect(write(paper), "simulation.agents.agent1.x0", r"agent agent1 .*= 1 >= beta2\.p0 = 1 ")


def test_leader_must_be_smooth_at_zero(paper, write):
    paper["leader"] = "sqrt(t)"
    p = write(paper)
    expect(p, "leader", r"y0\^\(1\)\(0\) of y0\(t\) = sqrt\(t\) is not a finite real number",
           line=yaml_line(p, "leader"))


# ----------------------------------------------------------------------------- dimensions

def test_phi_entries_differ_from_d(paper, write):
    paper["agents"][0]["phi"][2] = ["x2", "x1*x2"]
    p = write(paper)
    expect(p, "agents[0] (agent1).phi.2", r"has 2 entries but d = 1; give one expression per parameter",
           line=yaml_line(p, "agents", 0, "phi", 2), resolve=False)


def test_c_length_differs_from_fixed_order(paper, write):
    paper["agents"][1]["c"] = [2, 2, 2]
    p = write(paper)
    expect(p, "agents[1] (agent2).c", r"has 3 gains; give one number for every step or n = 2",
           line=yaml_line(p, "agents", 1, "c"), resolve=False)


def test_c_length_differs_from_chosen_order(bench, write):
    bench["agents"][0]["c"] = [1, 2, 3]
    p = write(bench)
    assert load_spec(p).at_order(3).agents[0].c == (1, 2, 3)
    expect(p, "agents[0] (chain).c", r"has 3 gains; give one number or n = 2", order=2,
           line=yaml_line(p, "agents", 0, "c"))


def test_gain_must_be_positive(paper, write):
    paper["agents"][1]["c"] = [2, 0]
    p = write(paper)
    expect(p, "agents[1] (agent2).c", r"every gain c_k must be positive", resolve=False)


@pytest.mark.parametrize("gamma, field, needle", [
    ([1, 2], "gamma", r"has 2 diagonal entries; it needs 1 or d = 1"),
    ([[1, 0], [0, 1]], "gamma[0]", r"has 2 entries; it needs 1"),
    ([[1], [1]], "gamma", r"is 2x1; Gamma must be 1x1"),
])
def test_gamma_size(paper, write, gamma, field, needle):
    paper["agents"][0]["gamma"] = gamma
    p = write(paper)
    expect(p, f"agents[0] (agent1).{field}", needle, line=yaml_line(p, "agents", 0, "gamma"), resolve=False)


@pytest.mark.parametrize("gamma", [-1, 0, [[1, 2], [2, 1]], [1, -0.5]])
def test_gamma_not_positive_definite(bench, write, gamma):
    bench["agents"][0]["gamma"] = gamma
    p = write(bench)
    expect(p, "agents[0] (chain).gamma", r"Gamma must be positive definite; its smallest eigenvalue is -?[0-9]",
           line=yaml_line(p, "agents", 0, "gamma"), resolve=False)


def test_gamma_not_symmetric(bench, write):
    bench["agents"][0]["gamma"] = [[1, 0.5], [0, 1]]
    p = write(bench)
    expect(p, "agents[0] (chain).gamma", r"Gamma must be symmetric", line=yaml_line(p, "agents", 0, "gamma"),
           resolve=False)


def test_full_gamma_is_accepted(bench, write):
    bench["agents"][0]["gamma"] = [[2, 0.5], [0.5, 1]]
    assert load_spec(write(bench)).at_order(3).agents[0].gamma == ((2, 0.5), (0.5, 1))


@pytest.mark.parametrize("key, value, needle", [
    ("theta", [0.7, 0.1], r"has 2 entries; it needs 1"),
    ("x0", [2, 0.6, 0], r"has 3 entries; it needs 2"),
    ("yhat0", [1], r"has 1 entry; it needs 2"),
    ("theta_hat0", [], r"has 0 entries; it needs 1"),
])
def test_simulation_vector_lengths(paper, write, key, value, needle):
    paper["simulation"]["agents"]["agent1"][key] = value
    p = write(paper)
    expect(p, f"simulation.agents.agent1.{key}", needle,
           line=yaml_line(p, "simulation", "agents", "agent1", key))


def test_simulation_vector_length_follows_the_chosen_order(bench, write):
    # yhat0 = y0, y0', y0'' at t = 0 for y0 = sin(t): the filter starts on the leader.
    bench["simulation"] = {"agents": {"chain": {"theta": [1, 1], "x0": [0.1, 0, 0], "yhat0": [0, 1, 0]}},
                           "cases": {"c1": {"chain": "1"}}}
    p = write(bench)
    assert load_spec(p).at_order(3).simulation.agents[0].x0 == (0.1, 0, 0)
    expect(p, "simulation.agents.chain.x0", r"has 3 entries; it needs 4", order=4)


def test_default_initial_filter_state_is_checked_too(bench, write):
    # yhat0 defaults to 0; at n = 3, z' = 0 - cos(0) = -1, so zbar = z'' + 2 lambda z' + lambda^2 z = -4.
    bench["simulation"] = {"agents": {"chain": {"theta": [1, 1], "x0": [0.1, 0, 0]}},
                           "cases": {"c1": {"chain": "1"}}}
    p = write(bench)
    expect(p, "simulation.agents.chain.yhat0", r"\|zbar\(0\)\| = 4 >= rho\.p0 = 2", order=3,
           line=yaml_line(p, "simulation", "agents", "chain"))


def test_simulation_agent_missing(paper, write):
    del paper["simulation"]["agents"]["agent4"]
    expect(write(paper), "simulation.agents.agent4", r"is missing; give theta and x0 for every agent")


def test_simulation_case_lacks_an_agent(paper, write):
    del paper["simulation"]["cases"]["case1"]["agent2"]
    expect(write(paper), "simulation.cases.case1.agent2", r"is missing")


# ----------------------------------------------------------------------------- names

def test_duplicate_agent_names(paper, write):
    paper["agents"][3]["name"] = "agent2"
    p = write(paper)
    expect(p, "agents[3].name", r"duplicate agent name 'agent2' \(also agents\[1\]\)", r"give every agent its own",
           line=yaml_line(p, "agents", 3), resolve=False)


@pytest.mark.parametrize("name", ["my plant", "int", "a;b", "2fast", "", "x" * 33, "__x", "_Reserved",
                                  "class", "paper-1", "caf\u00e9", 123, None, ["paper"]])
def test_plant_name_must_be_a_c_identifier(paper, write, name):
    paper["name"] = name
    p = write(paper)
    expect(p, "name", r"is not a valid C identifier; use letters, digits and underscores",
           line=yaml_line(p, "name"), resolve=False)


@pytest.mark.parametrize("name", ["a;b", "agent 1", "double"])
def test_agent_name_must_be_a_c_identifier(paper, write, name):
    paper["agents"][2]["name"] = name
    p = write(paper)
    expect(p, "agents[2].name", r"is not a valid C identifier", line=yaml_line(p, "agents", 2, "name"),
           resolve=False)


@pytest.mark.parametrize("name", ["paper", "plant_2", "_x", "P", "a" * 32])
def test_good_names_are_accepted(paper, write, name):
    paper["name"] = name
    assert load_spec(write(paper)).name == name


# ----------------------------------------------------------------------------- order

@pytest.mark.parametrize("order", [0, -1])
def test_fixed_order_below_one(paper, write, order):
    paper["order"] = order
    p = write(paper)
    expect(p, "order", rf"the order n = {order} must be at least 1", line=yaml_line(p, "order"), resolve=False)


def test_fixed_order_must_be_an_integer(paper, write):
    paper["order"] = 2.5
    expect(write(paper), "order", r"expected an integer, got 2\.5", resolve=False)


@pytest.mark.parametrize("order", [0, -3])
def test_option_order_below_one(order):
    expect(SPECS / "bench_chain.yaml", "--order", rf"the order n = {order} must be at least 1", order=order)


@pytest.mark.parametrize("order", [2.0, True, "3"])
def test_option_order_must_be_an_integer(order):
    expect(SPECS / "bench_chain.yaml", "--order", r"expected an integer order", order=order)


def test_order_above_maximum(write):
    expect(SPECS / "bench_chain.yaml", "--order", r"above the supported maximum", order=99)


def test_option_order_contradicts_fixed_order():
    p = SPECS / "paper.yaml"
    expect(p, "order", r"the spec fixes n = 2 but --order 3 was given", r"drop --order",
           line=yaml_line(p, "order"), order=3)


def test_generic_spec_without_order():
    expect(SPECS / "bench_chain.yaml", "order", r"leaves the order open", r"pass --order N", line=None)


def test_spec_without_order_needs_a_generic_entry(paper, write):
    del paper["order"]
    p = write(paper)
    expect(p, "agents[0] (agent1).phi", r"needs a generic 'k' entry", r"or set 'order'",
           line=yaml_line(p, "agents", 0, "phi"), resolve=False)


def test_fixed_step_beyond_fixed_order(paper, write):
    paper["agents"][0]["phi"][3] = ["x3"]
    p = write(paper)
    expect(p, "agents[0] (agent1).phi.3", r"step 3 is beyond the order n = 2",
           line=yaml_line(p, "agents", 0, "phi", 3), resolve=False)


def test_fixed_order_with_missing_step(paper, write):
    del paper["agents"][2]["phi"][2]
    expect(write(paper), "agents[2] (agent3).phi", r"phi_2 is missing; give step 2 or a generic 'k' entry",
           resolve=False)


# ----------------------------------------------------------------------------- YAML and keys

@pytest.mark.parametrize("text, line, needle", [
    ("name: paper\nagents: [\n", 3, r"malformed YAML"),
    ("name: paper\n  order: 2\n", 2, r"malformed YAML"),
    ("name: paper\nleader: 'sin(t)\n", 3, r"malformed YAML"),
    ("name: paper\n\tleader: sin(t)\n", 2, r"malformed YAML"),
    ("name: paper\nname: other\n", 2, r"duplicate key 'name'"),
])
def test_malformed_yaml(write, text, line, needle):
    p = write(text)
    with pytest.raises(SpecError) as info:
        load_spec(p)
    assert info.value.line == line, str(info.value)
    assert str(info.value).startswith(f"{p}:{line}: ")
    assert re.search(needle, str(info.value))


@pytest.mark.parametrize("text, needle", [
    ("", r"field '\(top level\)': expected a mapping, got nothing"),
    ("- a\n- b\n", r"expected a mapping, got a list"),
    ("just text\n", r"expected a mapping, got a string"),
])
def test_top_level_must_be_a_mapping(write, text, needle):
    p = write(text)
    with pytest.raises(SpecError, match=needle) as info:
        load_spec(p)
    assert str(p) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(SpecError, match="cannot read the spec file"):
        load_spec(tmp_path / "nope.yaml")


@pytest.mark.parametrize("where, key, field, guess", [
    ((), "oder", "oder", "order"),
    (("performance",), "gamma", "performance.gamma", None),
    (("agents", 0), "gama", "agents[0].gama", "gamma"),
    (("graph",), "edge", "graph.edge", "edges"),
    (("graph", "edges", 0), "wieght", "graph.edges[0].wieght", "weight"),
    (("performance", "rho"), "p_0", "performance.rho.p_0", "p0"),
    (("simulation",), "horizont", "simulation.horizont", "horizon"),
    (("simulation", "agents", "agent1"), "x_0", "simulation.agents.agent1.x_0", "x0"),
    ((), "zzz", "zzz", None),
])
def test_unknown_keys(paper, write, where, key, field, guess):
    node = paper
    for w in where:
        node = node[w]
    node[key] = 1
    p = write(paper)
    err = expect(p, field, r"unknown key; (did you mean '\w+'\? )?expected one of: ", line=yaml_line(p, *where, key))
    if guess:
        assert f"did you mean '{guess}'?" in err.reason
    elif key == "zzz":
        assert "did you mean" not in err.reason


@pytest.mark.parametrize("key", ["name", "agents", "graph", "leader", "performance"])
def test_missing_required_key(paper, write, key):
    del paper[key]
    expect(write(paper), key, r"is missing; this key is required", resolve=False)


@pytest.mark.parametrize("path, value, field, needle", [
    (("performance", "iota"), "fast", "performance.iota", r"expected a number, got a string"),
    (("performance", "rho", "p0"), float("inf"), "performance.rho.p0", r"must be a finite number"),
    (("performance", "rho", "p0"), float("nan"), "performance.rho.p0", r"must be a finite number"),
    (("performance", "rho", "p0"), 10 ** 400, "performance.rho.p0", r"must be a finite number"),
    (("agents", 0, "d"), 1.5, "agents[0] (agent1).d", r"expected an integer"),
    (("agents", 0, "d"), 0, "agents[0] (agent1).d", r"must be positive"),
    (("agents", 0, "filter_c"), True, "agents[0] (agent1).filter_c", r"got a boolean"),
    (("u_max",), -1, "u_max", r"must be positive"),
    (("description",), [1], "description", r"expected a string"),
])
def test_wrong_value_types(paper, write, path, value, field, needle):
    node = paper
    for w in path[:-1]:
        node = node[w]
    node[path[-1]] = value
    p = write(paper)
    expect(p, field, needle, line=yaml_line(p, *path), resolve=False)


# ----------------------------------------------------------------------------- the CLI: exit 2, nothing written

def _bad_specs(paper: dict) -> dict[str, object]:
    out: dict[str, object] = {}
    d = copy.deepcopy(paper)
    d["agents"][0]["phi"][1] = ["sin(x1) + x2"]
    out["strict_feedback"] = d
    d = copy.deepcopy(paper)
    d["graph"]["leader"] = {"agent4": 1}
    out["graph"] = d
    d = copy.deepcopy(paper)
    d["simulation"]["agents"]["agent1"]["yhat0"] = [3, 0.6]
    out["funnel"] = d
    d = copy.deepcopy(paper)
    d["agents"][0]["phi"][1] = ["__import__('os').system('touch PWNED')"]
    out["hostile"] = d
    out["malformed"] = "name: paper\nagents: [\n"
    return out


@pytest.mark.parametrize("case", ["strict_feedback", "graph", "funnel", "hostile", "malformed", "order"])
@pytest.mark.parametrize("command", [[], ["simulate"]])
def test_cli_exits_2_and_writes_nothing(paper, write, tmp_path, monkeypatch, capsys, case, command):
    from synth import cli
    monkeypatch.chdir(tmp_path)
    if case == "order":
        spec, extra = write(paper), ["--order", "3"]
    else:
        spec, extra = write(_bad_specs(paper)[case]), []
    before = sorted(p.name for p in tmp_path.iterdir())
    code = cli.main([*command, "--plant", str(spec), *extra, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith(f"synth: error: {spec}") and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before      # no out/, generated/ or results/


def test_exponent_numbers_without_a_dot_are_numbers():
    """YAML 1.1 would read `u_max: 1e6` as a string; the spec loader reads it as 1e6."""
    text = (SPECS / "paper.yaml").read_text().replace("order: 2\n", "order: 2\nu_max: 1e6\n")
    spec = loads_spec(text, "paper.yaml")
    assert spec.u_max == 1e6


@pytest.mark.parametrize("name", ["x\n$(shell touch PWNED)\n#.yaml", "a*b.yaml", "my spec.yaml", ".hidden.yaml",
                                  "sp\u00e9c.yaml", "a;b.yaml"])
def test_spec_file_name_must_be_safe_for_generated_headers(tmp_path, name):
    """The file name is printed into every generated file: it must not be able to inject code."""
    path = tmp_path / name
    path.write_text((SPECS / "paper.yaml").read_text())
    with pytest.raises(SpecError, match="rename the file"):
        load_spec(path)


def test_a_control_character_is_one_line_naming_it(write):
    # PyYAML's ReaderError is not a MarkedYAMLError: its own text adds an "in <unicode string>" line.
    p = write("name: pa\x07per\norder: 2\n")
    with pytest.raises(SpecError) as info:
        load_spec(p)
    assert "#x0007" in str(info.value) and "\n" not in str(info.value), str(info.value)
