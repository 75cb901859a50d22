"""docs/conf.py must not let a file planted in the clone shadow a library during `make docs`."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PLANT = "from pathlib import Path\nPath({marker!r}).write_text('ran')\n"
# What Sphinx does with conf.py: exec it with the current folder changed to the docs folder, then
# import the extensions (synth_reference imports synth, which imports casadi). -P: sphinx-build, a
# script, does not put the current folder on sys.path either.
EXEC_CONF = """
import os, sys
os.chdir({docs!r})
ns = {{"__file__": {conf!r}}}
exec(compile(open({conf!r}).read(), {conf!r}, "exec"), ns)
import casadi, numpy
print(casadi.__file__)
"""


def test_a_casadi_py_planted_beside_conf_py_is_not_imported(tmp_path):
    clone = tmp_path / "clone"
    docs = clone / "docs"
    shutil.copytree(ROOT / "docs" / "_ext", docs / "_ext")
    shutil.copy(ROOT / "docs" / "conf.py", docs / "conf.py")
    markers = []
    for k, where in enumerate((docs, docs / "_ext", clone)):
        for mod in ("casadi", "numpy"):
            marker = tmp_path / f"ran_{k}_{mod}"
            (where / f"{mod}.py").write_text(PLANT.format(marker=str(marker)))
            markers.append(marker)
    r = subprocess.run([sys.executable, "-P", "-c", EXEC_CONF.format(docs=str(docs), conf=str(docs / "conf.py"))],
                       cwd=docs, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert not [m.name for m in markers if m.exists()]
    assert str(tmp_path) not in r.stdout
