"""`synth eval --at POINT.json` on hostile files: every one is exit 2 with one line, fast.

Before the bounded reader these were an OverflowError, a ValueError, a RecursionError
and an unbounded read of /dev/zero.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import synth
from synth.cli import main
from synth.errors import SpecError
from synth.evaluate import load_point
from synth.evaluate.jsonio import MAX_BYTES, read_json

SPECS = Path(__file__).resolve().parents[1] / "specs"
PAPER = SPECS / "paper.yaml"
POINT = {"t": 0.3, "x": [0.9, 0.2], "yhat": [0.5, 0.4], "neighbors": {"3": [0.4, 0.3]},
         "theta_hat": [0.1], "chi": 0.2}
GOOD = json.dumps(POINT)


@pytest.fixture(scope="module")
def agent1():
    return synth.derive(synth.load_spec(PAPER)).agents[0]


def with_chi(literal: str) -> str:
    return GOOD.replace('"chi": 0.2', f'"chi": {literal}')


HOSTILE = [
    (with_chi("9" * 400), "chi", "400 digits"),                    # was OverflowError
    (with_chi("-" + "9" * 5001), "chi", "5001 digits"),            # was ValueError (int digits limit)
    (with_chi("1e400"), "chi", "double range"),                    # was inf, silently
    (with_chi("-1e400"), "chi", "double range"),
    (with_chi("NaN"), "chi", "NaN"),
    (with_chi("Infinity"), "chi", "Infinity"),
    (with_chi("1e13"), "chi", "magnitude"),
    (with_chi("12345678901234567"), "chi", "magnitude"),
    (GOOD.replace('"t": 0.3', '"t": -Infinity'), "t", "Infinity"),
    (GOOD.replace('"x": [0.9, 0.2]', '"x": [0.9, ' + "7" * 30 + "]"), "x[1]", "30 digits"),
    (GOOD.replace('"3": [0.4, 0.3]', '"3": [0.4, 1e999]'), "neighbors.3[1]", "double range"),
    (GOOD.replace('"theta_hat": [0.1]', '"theta_hat": ' + "9" * 401), "theta_hat[0]", "401 digits"),
]


@pytest.mark.parametrize("text, field, why", HOSTILE)
def test_hostile_numbers_name_the_key(agent1, tmp_path, text, field, why):
    p = tmp_path / "point.json"
    p.write_text(text)
    with pytest.raises(SpecError) as exc:
        load_point(p, agent1, where=str(p))
    assert exc.value.field == field and why in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("depth", [17, 1000, 100_000])
def test_deep_nesting_is_refused_before_decoding(agent1, tmp_path, depth):
    p = tmp_path / "deep.json"
    p.write_text(with_chi("[" * depth + "]" * depth))
    with pytest.raises(SpecError, match=f"nested {depth + 1} levels"):
        load_point(p, agent1, where=str(p))


def test_brackets_inside_strings_are_not_nesting(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"k": "[" * 5000 + '\\"{' * 100, "v": [[1]]}))
    assert read_json(p, where="s.json")["v"] == [[1]]


def test_a_file_without_end_is_refused_unread(agent1, monkeypatch):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    monkeypatch.setattr(os, "read", lambda *a: pytest.fail("a device was read"))
    with pytest.raises(SpecError, match="is a character device, not a regular file"):
        load_point("/dev/zero", agent1, where="/dev/zero")


def test_a_file_just_over_the_cap_is_refused_and_one_at_the_cap_is_read(tmp_path):
    body = json.dumps({"pad": ""})
    at_cap = body.replace('""', '"' + " " * (MAX_BYTES - len(body)) + '"')
    p = tmp_path / "big.json"
    p.write_text(at_cap)
    assert len(p.read_bytes()) == MAX_BYTES and "pad" in read_json(p, where="big.json")
    p.write_text(at_cap + " ")
    with pytest.raises(SpecError, match="larger than"):
        read_json(p, where="big.json")


def test_non_utf8_and_broken_json_are_one_line_errors(tmp_path):
    p = tmp_path / "bad.json"
    p.write_bytes(b'{"t": "\xff"}')
    with pytest.raises(SpecError, match="UTF-8"):
        read_json(p, where="bad.json")
    p.write_text('{"t": 1,\n "x": }')
    with pytest.raises(SpecError) as exc:
        read_json(p, where="bad.json")
    assert exc.value.line == 2 and "\n" not in str(exc.value)


def test_dict_points_keep_the_nonfinite_status_but_bound_finite_magnitudes(agent1):
    # The library API may pass NaN (that is what status nonfinite_input reports) ...
    assert load_point(dict(POINT, chi=float("nan")), agent1).chi != 0.2
    # ... but neither a finite absurdity nor an integer beyond double range.
    for chi in (1e300, 10 ** 400):
        with pytest.raises(SpecError) as exc:
            load_point(dict(POINT, chi=chi), agent1)
        assert exc.value.field == "chi"


def test_cli_exit_2_with_one_line_for_each_hostile_file(tmp_path, capsys):
    files = [t for t, _, _ in HOSTILE] + [with_chi("[" * 100_000 + "]" * 100_000)]
    for k, text in enumerate(files):
        p = tmp_path / f"p{k}.json"
        p.write_text(text)
        rc = main(["eval", "--plant", str(PAPER), "--agent", "1", "--at", str(p)])
        out, err = capsys.readouterr()
        assert rc == 2 and out == "" and err.startswith("synth: error:") and err.count("\n") == 1, (k, err)
        assert f"p{k}.json" in err


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(alphabet='{}[]",:0123456789.eE-+ NaInfityrulsx\\', max_size=200))
def test_arbitrary_text_never_escapes_as_anything_but_a_spec_error(agent1, tmp_path, text):
    p = tmp_path / "fuzz.json"
    p.write_text(text)
    try:
        load_point(p, agent1, where="fuzz.json")
    except SpecError as exc:
        assert "\n" not in str(exc)
