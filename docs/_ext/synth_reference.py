"""Sphinx extension: the spec, campaign and CLI references, written from synth's own tables.

On ``builder-inited`` it writes ``docs/_generated/{spec,campaign,cli,composition,tune}.rst`` from

* :func:`synth.spec.schema.spec_schema` (whose keys are :data:`synth.spec.fields.SECTIONS`, the
  validator's table, and whose ``simulation.network`` part is built from the tables of
  :mod:`synth.network.model`);
* :data:`synth.campaign.config.SECTIONS` and ``DESCRIPTIONS`` (the campaign validator's table);
* the argument parser of ``synth`` (``synth.cli._parser()``);
* the composition table of :mod:`synth.compose` (what composes with what);
* :data:`synth.tune.config.KEYS` and :func:`synth.tune.params.all_tunables` (TUNE.yaml and what it tunes).

The pages of docs/ include those files, so the references cannot drift from the code: a key or
an option added to synth appears in the next ``make docs``. ``python docs/_ext/synth_reference.py``
writes them without Sphinx (the doc tests call :func:`write_all`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parents[1]
OUT = DOCS / "_generated"


def _esc(text: str) -> str:
    """Text for an rst table cell: inline markup characters escaped."""
    return " ".join(str(text).split()).replace("\\", "\\\\").replace("*", "\\*").replace("`", "\\`") \
        .replace("|", "\\|").replace("_", "\\_")


def _type(s: dict[str, Any]) -> str:
    if "enum" in s:
        return "one of " + ", ".join(str(v) for v in s["enum"])
    if "oneOf" in s:
        return " or ".join(_type(x) for x in s["oneOf"])
    t = s.get("type")
    if t is None:
        return "mapping" if "properties" in s else "any"
    kinds = t if isinstance(t, list) else [t]
    words = {"number": "number", "integer": "integer", "string": "string", "array": "list",
             "object": "mapping", "null": "null", "boolean": "true/false"}
    out = " or ".join(words.get(k, k) for k in kinds)
    if "array" in kinds and isinstance(s.get("items"), dict):
        out += f" of {_type(s['items'])}"
    lo = s.get("minimum", s.get("exclusiveMinimum"))
    hi = s.get("maximum", s.get("exclusiveMaximum"))
    if lo is not None or hi is not None:
        left = "(" if "exclusiveMinimum" in s else "["
        right = ")" if "exclusiveMaximum" in s else "]"
        out += f" in {left}{'' if lo is None else f'{lo:g}'}, {'' if hi is None else f'{hi:g}'}{right}"
    return out


def _walk(s: dict[str, Any], path: str, rows: list[tuple[str, str, str, str]]) -> None:
    """Rows (key path, required, type, description) of every mapping below schema ``s``."""
    for alt in s.get("oneOf", []):
        if "properties" in alt:
            _walk(alt, path, rows)
    props = s.get("properties", {})
    required = set(s.get("required", ()))
    for key in props:
        sub = props[key]
        full = f"{path}.{key}" if path else key
        rows.append((full, "yes" if key in required else "no", _type(sub), sub.get("description", "")))
        _walk(sub, full, rows)
    items = s.get("items")
    if isinstance(items, dict) and "properties" in items:
        _walk(items, f"{path}[]", rows)
    extra = s.get("additionalProperties")
    if isinstance(extra, dict) and ("properties" in extra or "additionalProperties" in extra):
        _walk(extra, f"{path}.<name>", rows)
    for pat, sub in s.get("patternProperties", {}).items():
        if isinstance(sub, dict) and "properties" in sub:
            _walk(sub, f"{path}.<{pat}>", rows)


def _table(title: str, header: tuple[str, ...], rows: list[tuple[str, ...]], widths: str) -> str:
    lines = [f".. list-table:: {title}", "   :header-rows: 1", f"   :widths: {widths}", ""]
    for row in (header, *rows):
        lines.append(f"   * - ``{row[0]}``" if row is not header else f"   * - {row[0]}")
        lines += [f"     - {_esc(c) if row is not header else c}" for c in row[1:]]
    return "\n".join(lines) + "\n"


def spec_keys() -> list[tuple[str, str, str, str]]:
    """Every key a plant spec may hold, as (path, required, type, description)."""
    from synth.spec.schema import spec_schema
    rows: list[tuple[str, str, str, str]] = []
    _walk(spec_schema(), "", rows)
    return rows


def law_rows() -> list[tuple[str, str, str, str]]:
    """Every tracking-law family with the parameters its ``law: {family: NAME, ...}`` mapping takes,
    as (family, key, default, meaning); a family without parameters has one row of its own."""
    from synth import families
    from synth.spec.records import DEFAULT_STEP_FUNNEL
    rows = []
    for name, fam in families.families().items():
        keys = [(k, f"{v:g}", fam.meanings[k] + (" (> 0)" if k in fam.positive and "> 0" not in fam.meanings[k]
                                                  else "")) for k, v in sorted(fam.params.items())]
        if fam.takes_funnels:
            keys.append(("funnels", "see meaning",
                         "one funnel {p0, pinf} per step k, rho_k(t) = (p0 - pinf) exp(-iota t) + pinf bounding xi_k "
                         f"(0 < pinf < p0); steps not given take beta2 (step 1) and p0 = {DEFAULT_STEP_FUNNEL.p0:g}, "
                         f"pinf = {DEFAULT_STEP_FUNNEL.pinf:g} (the others)"))
        rows += [(name, k, d, m) for k, d, m in keys] or [(name, "(none)", "none", fam.summary)]
    return rows


def spec_rst() -> str:
    rows = spec_keys()
    head = (".. This file is written by docs/_ext/synth_reference.py from synth.spec.schema; do not edit.\n\n"
            "Every key the validator accepts, with its type and meaning (the JSON Schema that\n"
            "``synth schema`` prints holds the same). ``<name>`` stands for a name you choose (an agent,\n"
            "a case, an edge ``FROM->TO``); ``[]`` for every entry of a list. Times are in seconds.\n\n")
    laws = ("\nThe parameters of each tracking-law family, given as ``law: {family: NAME, key: value}``\n"
            "(``law: NAME`` takes every default):\n\n")
    return (head + _table("Plant spec keys", ("key", "required", "type", "meaning"), rows, "28 8 24 40")
            + laws + _table("Law family parameters", ("family", "key", "default", "meaning"), law_rows(),
                            "20 12 10 58"))


def campaign_keys() -> list[tuple[str, str, str]]:
    from synth.campaign.config import DESCRIPTIONS, SECTIONS
    rows = []
    for section, (required, optional) in SECTIONS.items():
        for key in sorted(required | optional):
            full = f"{section}.{key}" if section else key
            rows.append((full, "yes" if key in required else "no", DESCRIPTIONS[full]))
    return rows


def campaign_rst() -> str:
    import synth.campaign.config as cfg
    head = (".. This file is written by docs/_ext/synth_reference.py from synth.campaign.config; do not edit.\n\n"
            "Every key of ``campaign.yaml`` the validator accepts (``required`` within its mapping).\n\n")
    example = cfg.__doc__.split("::", 1)[1].split("\n\n")[1] if cfg.__doc__ and "::" in cfg.__doc__ else ""
    out = head + _table("campaign.yaml keys", ("key", "required", "meaning"), campaign_keys(), "30 10 60")
    if example:
        out += "\nA complete example:\n\n.. code-block:: yaml\n\n" + example + "\n"
    return out


def tune_keys() -> list[tuple[str, str]]:
    from synth.tune.config import KEYS
    return list(KEYS.items())


def tune_parameters() -> list[tuple[str, str, str]]:
    from synth.tune.params import all_tunables
    return [(t.name, f"{t.low:g} .. {t.high:g}", t.what) for t in all_tunables().values()]


def tune_rst() -> str:
    head = (".. This file is written by docs/_ext/synth_reference.py from synth.tune.config and "
            "synth.tune.params; do not edit.\n\n")
    return (head + _table("TUNE.yaml keys (every one optional)", ("key", "meaning"), tune_keys(), "25 75")
            + "\n" + _table("Tunable parameters (factors on the spec's values)", ("name", "default factors", "what"),
                            tune_parameters(), "20 20 60"))


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def cli_options() -> dict[str, list[argparse.Action]]:
    """The documented (not suppressed) actions of every command ("" is the top level)."""
    from synth.cli import _parser
    top = _parser()
    out = {"": [a for a in top._actions if a.option_strings and a.help != argparse.SUPPRESS]}
    for name, p in _subparsers(top).items():
        out[name] = [a for a in p._actions if a.help != argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)]
    return out


def cli_rst() -> str:
    from synth.cli import _parser
    top = _parser()
    subs = _subparsers(top)
    lines = [".. This file is written by docs/_ext/synth_reference.py from synth.cli._parser(); do not edit.", "",
             "``synth`` with no command name runs ``generate``. Every command exits 0 on success, 2 on a",
             "bad spec or option (one line on stderr, naming the field), 1 when a simulation breaks a bound.", ""]
    for name, acts in cli_options().items():
        p = top if name == "" else subs[name]
        title = "synth (top level)" if name == "" else f"synth {name}"
        lines += [title, "-" * len(title), ""]
        if name:
            desc = next((a.help for a in top._actions if isinstance(a, argparse._SubParsersAction)
                         for c in a._choices_actions if c.dest == name), "")
            if desc:
                lines += [_esc(desc[0].upper() + desc[1:]) + ".", ""]
        usage = p.format_usage().strip().removeprefix("usage: ")
        lines += ["::", "", "    " + " ".join(usage.split()), ""]
        rows = []
        for a in acts:
            flag = ", ".join(a.option_strings) if a.option_strings else (a.metavar or a.dest)
            if a.option_strings and a.nargs != 0:
                flag += f" {a.metavar or a.dest.upper()}" if not isinstance(a.metavar, tuple) else ""
            text = a.help or ""
            if a.choices and a.option_strings:
                text += f" (choices: {', '.join(str(c) for c in a.choices)})"
            rows.append((flag, text % {"default": a.default, "prog": "synth"} if "%(" in text else text))
        if rows:
            lines.append(_table(f"{title} options", ("option", "meaning"), rows, "30 70"))
    return "\n".join(lines) + "\n"


def composition_rst() -> str:
    """The composition table of :mod:`synth.compose`: a grid of every command against every
    feature, then each cell that is refused, n/a or applied with a note, with its reason."""
    from synth import compose
    feats = compose.features()
    rows = [(compose.COMMANDS[c], *[x.kind for _, x in cells]) for c, cells in compose.matrix()]
    head = (".. This file is written by docs/_ext/synth_reference.py from synth.compose; do not edit.\n\n")
    lines = [f".. list-table:: What composes: every command against every feature", "   :header-rows: 1",
             "   :stub-columns: 1", ""]
    lines.append("   * - command")
    lines += [f"     - {_esc(label)}" for label, _ in feats.values()]
    for row in rows:
        lines.append(f"   * - {_esc(row[0])}")
        lines += [f"     - {k}" for k in row[1:]]
    notes = ["", "Why, for every cell that is not plainly applied:", ""]
    for c, cells in compose.matrix():
        for f, x in cells:
            if x.note:
                notes.append(f"* **{_esc(compose.COMMANDS[c])}** with **{_esc(feats[f][0])}** ({x.kind}): "
                             f"{_esc(x.note)}")
    notes += ["", "Pairs of features that no command combines:", ""]
    notes += [f"* {' and '.join(_esc(feats[f][0]) for f in sorted(pair))}: {_esc(why)}"
              for pair, why in compose.conflicts().items()]
    return head + "\n".join(lines) + "\n" + "\n".join(notes) + "\n"


def write_all(out: Path = OUT) -> list[Path]:
    out.mkdir(exist_ok=True)
    written = []
    for name, text in (("spec", spec_rst()), ("campaign", campaign_rst()), ("cli", cli_rst()),
                       ("composition", composition_rst()), ("tune", tune_rst())):
        path = out / f"{name}.rst"
        if not path.exists() or path.read_text() != text:     # unchanged files keep Sphinx's cache
            path.write_text(text)
        written.append(path)
    return written


def setup(app):
    app.connect("builder-inited", lambda app: write_all())
    return {"version": "1", "parallel_read_safe": True}


if __name__ == "__main__":
    for p in write_all():
        print(p)
