"""The docs speak to users: no references to the project's issue tracker, the campaign format in
docs/ (not in a source file), the system packages named in the README, and every key of the spec
reference with a meaning."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]


def test_no_page_refers_to_an_issue_of_the_project():
    bad = [f"{p.name}:{k}: {line.strip()}" for p in PAGES for k, line in enumerate(p.read_text().splitlines(), 1)
           if re.search(r"\b[Ii]ssues? ?#?\d", line)]
    assert not bad, bad


def test_the_campaign_format_is_in_the_docs_not_in_a_source_file():
    text = (DOCS / "campaigns.md").read_text()
    assert not re.search(r"documented in `?synth/", text)
    assert "## The format of campaign.yaml" in text and "_generated/campaign.rst" in text
    sys.path.insert(0, str(DOCS / "_ext"))
    import synth_reference

    from synth.campaign.config import SWEEP_PARAMETERS
    rst = synth_reference.campaign_rst()
    assert "A complete example" in rst and "sweep:" in rst
    for name in SWEEP_PARAMETERS:          # every sweepable name, explained on the page
        assert f"`{name}`" in text, name


def test_the_readme_names_the_system_packages_of_pil_and_dds():
    from synth.emit.nodes import DEBIAN_PACKAGE
    from synth.pil.build import DEBIAN
    readme = (ROOT / "README.md").read_text()
    package = r"[a-z0-9][a-z0-9.+-]*-[a-z0-9.+-]+"
    wanted = {DEBIAN_PACKAGE} | {w for v in DEBIAN.values() for w in re.findall(package, v)}
    assert {"cyclonedds-dev", "qemu-system-arm", "gcc-arm-none-eabi", "libnewlib-arm-none-eabi"} <= wanted
    for pkg in wanted:
        assert f"`{pkg}`" in readme, pkg


def _reference():
    sys.path.insert(0, str(DOCS / "_ext"))
    import synth_reference
    return synth_reference


def test_every_key_of_the_spec_reference_has_a_meaning():
    empty = [row[0] for row in _reference().spec_keys() if not row[3].strip()]
    assert not empty, empty


def test_every_law_family_parameter_is_in_the_spec_reference_with_its_meaning():
    from synth import families
    ref = _reference()
    rows = {(f, k): m for f, k, _d, m in ref.law_rows()}
    for name, fam in families.families().items():
        keys = [*fam.params, *(["funnels"] if fam.takes_funnels else [])] or ["(none)"]
        for k in keys:
            assert rows.get((name, k), "").strip(), (name, k)
    rst = ref.spec_rst()
    assert "Law family parameters" in rst and "omega\\_n" in rst and "direction" in rst
