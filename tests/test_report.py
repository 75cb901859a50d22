"""The Markdown report: structure, equations, balanced LaTeX and atomic writing."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import synth
from synth.analysis import render_report, write_report
from synth.errors import OutputError

SPECS = Path(__file__).resolve().parent.parent / "specs"


def displays(text: str) -> list[str]:
    """The bodies of the $$ ... $$ displays."""
    parts = text.split("$$")
    assert len(parts) % 2 == 1, "an unclosed $$ display"
    return parts[1::2]


def inline_math(text: str) -> list[str]:
    outside = "".join(text.split("$$")[0::2])
    parts = outside.split("$")
    assert len(parts) % 2 == 1, "an unclosed $ in the text"
    return parts[1::2]


def balanced(tex: str) -> bool:
    """Braces balance (ignoring escaped \\{ \\}), and so do \\left/\\right and \\begin/\\end."""
    depth = 0
    for m in re.finditer(r"\\[{}]|[{}]", tex):
        if m.group() in ("{", "}"):
            depth += 1 if m.group() == "{" else -1
            if depth < 0:
                return False
    if depth:
        return False
    if len(re.findall(r"\\left\b", tex)) != len(re.findall(r"\\right\b", tex)):
        return False
    return re.findall(r"\\begin\{(\w+)\}", tex) == re.findall(r"\\end\{(\w+)\}", tex)


def check_latex(text: str) -> None:
    for tex in displays(text) + inline_math(text):
        assert balanced(tex), f"unbalanced LaTeX: {tex[:200]}"


@pytest.fixture(scope="module")
def paper_report():
    return render_report(synth.load_spec(SPECS / "paper.yaml").at_order())


def test_balanced_checker_can_fail():
    assert balanced(r"\frac{a}{b} \left( x \right)")
    assert not balanced(r"\frac{a}{b")
    assert not balanced(r"\left( x")
    assert not balanced(r"\begin{aligned} x")
    with pytest.raises(AssertionError):
        check_latex("text $$ \\frac{a}{b $$ more")


def test_paper_report_structure(paper_report):
    text = paper_report
    for heading in ("# The control law of `paper`", "## Spec parameters", "## Topology", "## Design warnings",
                    "## Sizes", "## The recursion"):
        assert heading in text
    for i, name in enumerate(("agent1", "agent2", "agent3", "agent4"), 1):
        section = text.split(f"## Agent {i}: `{name}`")[1].split("## Agent")[0]
        for sub in ("### Plant", "### Filter", "### Step 1", "### Step 2", "### Update laws"):
            assert sub in section, (name, sub)
        # the paper's notation, one named quantity per display
        for tex in (rf"\zeta_{{{i}}} =", rf"e_{{{i},1}} =", rf"\mu_{{{i}}} =", rf"\alpha_{{{i},1}} =",
                    rf"\frac{{\partial \alpha_{{{i},1}}}}{{\partial x_{{{i},1}}}} =", rf"e_{{{i},2}} =",
                    rf"\omega_{{{i},2}} =", rf"\tau_{{{i},2}} =", rf"\bar{{u}}_{{{i}}} =", rf"\nu_{{{i}}} =",
                    rf"N(\chi_{{{i}}})", rf"\dot{{\hat\theta}}_{{{i}}} = \Gamma_{{{i}}}"):
            assert tex in section, (name, tex)
    # agent 3 is the pinned one: the leader's sin t and cos t appear in its filter only
    a3 = text.split("## Agent 3")[1].split("## Agent 4")[0]
    assert r"\sin{\left(t \right)}" in a3 and r"\cos{\left(t \right)}" in a3
    a1 = text.split("## Agent 1")[1].split("## Agent 2")[0]
    assert r"\hat{y}_{1} - \hat{y}_{3}" in a1
    assert "0.41582" in text                       # sigma_min(L+B) of docs/paper-corrections.md
    assert "0.03 + 2.37 e^{- t}" in text           # beta_2(t)
    check_latex(text)


def test_paper_step2_is_written_with_named_quantities(paper_report):
    ubar = [d for d in displays(paper_report) if d.strip().startswith(r"\bar{u}_{1} =")][0]
    # mu e_1 is the coupling at n = 2, and the partials stay symbols instead of being expanded
    assert r"e_{1,1} \mu_{1}" in ubar
    assert r"\frac{\partial \alpha_{1,1}}{\partial \hat{\theta}_{1}} \tau_{1,2}" in ubar
    assert r"\log" not in paper_report and r"\ln" in paper_report


@pytest.mark.parametrize("n", [1, 2, 3])
def test_bench_chain_reports(n):
    text = render_report(synth.load_spec(SPECS / "bench_chain.yaml"), order=n)
    assert f"at order\n$n = {n}$" in text
    for k in range(1, n + 1):
        assert f"### Step {k}:" in text
    assert f"### Step {n + 1}:" not in text
    assert r"\bar{u}_{1} =" in text
    if n == 1:
        assert r"\bar{u}_{1} = - \alpha_{1,1} - \nu_{1}" in text
        assert r"\dot\chi_{1} = \mu_{1} e_{1,1} \bar u_{1}" in text
    if n == 3:
        assert r"\frac{\partial^{2} \alpha_{1,1}}{\partial x_{1,1}^{2}} =" in text
        assert r"\begin{aligned}" in text          # long sums are broken over lines
        assert r"\dot\chi_{1} = e_{1,3} \bar u_{1}" in text
    # no single display line runs on for pages
    assert max(len(line) for line in text.splitlines()) < 3000
    check_latex(text)


def test_large_order_gives_sizes_and_a_warning():
    text = render_report(synth.load_spec(SPECS / "bench_chain.yaml"), order=5, samples=100)
    assert "LaTeX of the law is omitted" in text
    assert "## Sizes" in text and "`control_k0`" in text
    assert "### Step" not in text
    assert "**Warning**" in text                   # median |u| near 1e18 at n = 5 (docs/paper-corrections.md)
    check_latex(text)


def test_write_report_is_atomic(tmp_path):
    design = synth.load_spec(SPECS / "bench_chain.yaml").at_order(2)
    out = tmp_path / "sub" / "report.md"
    assert write_report(design, out) == out
    assert out.read_text().startswith("# The control law of `bench_chain`")
    assert [p.name for p in out.parent.iterdir()] == ["report.md"]   # no temporary left behind
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError):
        write_report(design, blocker / "report.md")
    assert blocker.read_text() == "x"
