"""The law's status codes, shared by every backend and by ``synth eval``.

They are the generated C's ``<NAME>_OK`` .. ``<NAME>_NONFINITE_OUTPUT`` (the templates print
the same numbers): 0 when the law is defined (|zeta| < 1, inputs and outputs finite),
otherwise the outputs must not be used.
"""

from __future__ import annotations

OK = 0
PERFORMANCE_VIOLATED = 1     # a funnel was left: |zeta_filter| >= 1 or |zeta_track| >= 1
NONFINITE_INPUT = 2
NONFINITE_OUTPUT = 3         # the law overflowed (e.g. the Nussbaum gain exp(chi^2))

NAMES = {OK: "ok", PERFORMANCE_VIOLATED: "performance_violated",
         NONFINITE_INPUT: "nonfinite_input", NONFINITE_OUTPUT: "nonfinite_output"}

# What a failure message says about a status other than a funnel left.
DESCRIPTIONS = {NONFINITE_INPUT: "a non-finite input",
                NONFINITE_OUTPUT: "a non-finite output (the law overflowed)"}
