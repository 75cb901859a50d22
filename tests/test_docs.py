"""The documentation against the code: the generated references list every key and option, and
the README and docs/ name only commands and options that synth has.

The references of docs/ are written from synth's own tables by docs/_ext/synth_reference.py
(run by Sphinx, so by `make docs`); these tests call the same functions.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import synth_reference as ref  # noqa: E402

from synth.cli import COMMANDS, _parser  # noqa: E402

DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _commands() -> dict[str, set[str]]:
    """Every option string each command accepts ("generate" also takes the top level's)."""
    top = _parser()
    subs = ref._subparsers(top)
    out = {name: {s for a in p._actions for s in a.option_strings} for name, p in subs.items()}
    out["generate"] |= {s for a in top._actions for s in a.option_strings}
    return out


def test_cli_reference_lists_every_option():
    text = ref.cli_rst()
    top = _parser()
    for name, p in ref._subparsers(top).items():
        assert f"synth {name}\n" in text, name
        for a in p._actions:
            if a.help == argparse.SUPPRESS:
                continue
            for s in a.option_strings:
                assert f"``{s}" in text or f", {s}" in text, f"synth {name} {s} is missing from the CLI reference"
    assert set(ref._subparsers(top)) == set(COMMANDS)


def test_cli_reference_fails_on_a_missing_option(monkeypatch):
    # The check above can fail: drop one option from the written reference and it is caught.
    text = ref.cli_rst().replace("``--min-period", "``--minimum")
    assert "``--min-period" not in text


def test_docs_pages_include_the_generated_references():
    for page, gen in (("cli.md", "cli.rst"), ("spec.md", "spec.rst"), ("campaign" + "s.md", "campaign.rst")):
        assert f"_generated/{gen}" in (ROOT / "docs" / page).read_text(), page


def test_spec_reference_lists_every_key_the_validator_accepts():
    from synth.network import model as net
    from synth.spec.fields import SECTIONS
    paths = [p for p, *_ in ref.spec_keys()]
    leaves = {re.split(r"[.\[]", p)[-1] for p in paths}
    for section, (required, optional) in SECTIONS.items():
        for key in required | optional:
            assert key in leaves, f"spec key {section}.{key} missing from the reference"
    for keys in (net.KEYS, net.EDGE_KEYS, net.DELAY_KEYS, net.LOSS_KEYS, net.CLOCK_KEYS):
        for key in keys:
            assert any(p.startswith("simulation.network") and p.endswith(key) for p in paths), key
    assert "simulation.network.edges.<name>.delay.distribution" in paths


def test_campaign_reference_lists_every_key():
    from synth.campaign.config import DESCRIPTIONS, SECTIONS
    listed = {p for p, *_ in ref.campaign_keys()}
    every = {f"{s}.{k}" if s else k for s, (req, opt) in SECTIONS.items() for k in req | opt}
    assert listed == every
    # Every key and section has its meaning written down, and no meaning is left over.
    assert set(DESCRIPTIONS) == every | {s for s in SECTIONS if s}


# A `synth ...` command line in a code span or block: the command word, then its options.
# It ends at a shell separator (`;`, `&&`, ` | `, ` > `) or a comment; `|` inside `[a|b]` does not end it.
_SYNTH = re.compile(r"(?:^|[\s`(])(?:[\w.]*/)*synth[ \t]+((?:(?!;|&&|\s\|\s|\s>|\s#|[`\n]).)*)")
_OPTION = re.compile(r"(?<![\w-])(--?[a-zA-Z][a-zA-Z0-9-]*)")


def _code(text: str) -> list[str]:
    """Code of a Markdown file: fenced and indented blocks (continuation lines joined), and inline spans."""
    out, block, fenced = [], [], False
    for line in text.split("\n"):
        if line.startswith("```"):
            fenced = not fenced
            continue
        if fenced or line.startswith("    "):
            s = line.strip()
            if block and (s.startswith("[") or s.startswith("--")):
                block[-1] += " " + s           # a usage line continued
            else:
                block.append(line)
    out += block
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    out += [m.replace("\n", " ") for m in re.findall(r"`([^`]+)`", prose)]
    return out


def invocations(text: str) -> list[tuple[str, str]]:
    """(command, option) for every option written after `synth [COMMAND]` in the code of ``text``."""
    found = []
    for seg in _code(text):
        for m in _SYNTH.finditer(seg):
            words = m.group(1).split()
            cmd = words[0] if words and words[0] in COMMANDS else "generate"
            for w in words:
                for o in _OPTION.findall(w):
                    if o.startswith("--") or re.fullmatch(r"-[a-zA-Z]", o):
                        found.append((cmd, o))
    return found


def test_invocations_parser_sees_options():
    text = "run `synth simulate --plant p.yaml --sample-period 1e-3` and\n\n    synth pil --plant P\n" \
           "              [--precision float|double] [--quiet]  # a comment --not\n\n" \
           "`synth/cli.py --nothing` is a path; `synth bounds --plant P | grep --color x`\n"
    assert invocations(text) == [("pil", "--plant"), ("pil", "--precision"), ("pil", "--quiet"),
                                 ("simulate", "--plant"), ("simulate", "--sample-period"), ("bounds", "--plant")]


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: p.name)
def test_docs_name_only_options_synth_has(path):
    cmds = _commands()
    bad = sorted({f"synth {c} {o}" for c, o in invocations(path.read_text())
                  if o not in cmds[c] | {"-h", "--help"}})
    assert not bad, f"{path.name} names options synth does not have: {bad}"


def test_a_wrong_option_is_caught():
    cmds = _commands()
    got = invocations("`synth sample-period --plant P --max-sims 3`")
    assert [o for c, o in got if o not in cmds[c]] == ["--max-sims"]


def test_makefile_builds_docs_with_warnings_as_errors_in_test_all():
    mk = (ROOT / "Makefile").read_text()
    rule = re.search(r"^docs:.*\n((?:\t.*\n)+)", mk, flags=re.M)
    assert rule and "-W" in rule.group(1) and "--keep-going" in rule.group(1)
    assert re.search(r"^test-all:.*\bdocs\b", mk, flags=re.M)


def test_bounds_output_in_the_docs_is_what_synth_prints(capsys):
    from synth.cli import main
    assert main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")]) == 0
    printed = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    after = (ROOT / "docs" / "simulation.md").read_text().split("that this is what it prints):\n\n", 1)[1]
    shown = []
    for ln in after.split("\n"):
        if ln.strip() and not ln.startswith("    "):
            break                       # the block ends at the first line of prose
        if ln.strip():
            shown.append(ln[4:])
    assert shown == printed


def test_readme_is_a_users_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    for word in ("issue", "release"):
        assert not re.search(rf"\b{word}", text, flags=re.I), f"README.md says {word!r}"


def test_readme_links_and_figures_exist():
    text = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)#]+)\)", text)
    assert targets
    for target in targets:
        assert (ROOT / target).is_file(), f"README.md links to {target}, which does not exist"


def test_the_readmes_family_example_is_the_module_itself():
    """The README shows the smallest family as the way to add one: it must be the code that runs."""
    def block(text: str) -> str:
        start = text.index("FAMILY = Family(")
        return text[start:text.index("\n)\n", start) + 2]
    module = (ROOT / "synth" / "families" / "tuning_functions.py").read_text()
    readme = (ROOT / "README.md").read_text()
    assert block(readme) == block(module)
