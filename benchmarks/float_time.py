"""What a float controller loses when t is counted for hours (issue 9, section 2, "Time").

    .venv/bin/python benchmarks/float_time.py

The pinned agent (agent3) of specs/paper.yaml (leader sin(t) computed inside the C) and of
tests/data/paper_input.yaml (`leader: input`, the reference fed in) is evaluated by the
generated float package at t held in float, against the double package at the exact t, at
a point on the reference (yhat = y0 + 0.01, x = yhat + 0.005). Printed per t: the float
spacing of t, the relative error of rho(t) (from zeta_filter = zbar/rho), and the error of
nu for both specs. A second table: the error of t itself when firmware adds dt = 1 ms to a
float sum each sample instead of computing (float)(k * dt).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.emit.cache import cached_wrapper  # noqa: E402
from synth.law.backstepping import derive  # noqa: E402
from synth.spec.model import load_spec  # noqa: E402

# off the integers, where float holds t exactly: a sample time k * dt is generally not
TIMES = (1.2345, 10.2345, 60.2345, 600.2345, 3600.2345, 36000.2345)


def point(t: float):
    y0 = (math.sin(t), math.cos(t), -math.sin(t))
    yhat = (y0[0] + 0.01, y0[1])
    return y0, yhat, (yhat[0] + 0.005, yhat[1])


def main() -> None:
    expr = derive(load_spec(ROOT / "specs" / "paper.yaml").at_order())
    inp = derive(load_spec(ROOT / "tests" / "data" / "paper_input.yaml").at_order())
    pkgs = {(k, p): cached_wrapper(law, p).AGENTS[2] for k, law in (("expr", expr), ("input", inp))
            for p in ("double", "float")}
    print("t [s]      | float spacing of t | rel. err rho(t) | |nu err| leader: sin(t) | |nu err| leader: input | |nu|")
    print("-----------|--------------------|-----------------|------------------------|-----------------------|------")
    for t in TIMES:
        tf = float(np.float32(t))
        y0, yhat, _ = point(t)
        ref = pkgs[("expr", "double")].filter(t, yhat)
        got_e = pkgs[("expr", "float")].filter_status(tf, yhat)[1]
        got_i = pkgs[("input", "float")].filter_status(tf, yhat, y0=y0)[1]
        rho_err = abs(got_i.zeta_filter / ref.zeta_filter - 1)
        print(f"{t:10.4f} | {np.spacing(np.float32(t)):18.3g} | {rho_err:15.2g} | "
              f"{abs(got_e.nu - ref.nu):22.3g} | {abs(got_i.nu - ref.nu):21.3g} | {abs(ref.nu):.3g}")
    print()
    dt = 1e-3
    print("samples k (t = k ms) | t as a float sum of dt: error [s] | (float)(k dt): error [s]")
    print("---------------------|-----------------------------------|-------------------------")
    acc = np.cumsum(np.full(36_000_000, np.float32(dt), dtype=np.float32), dtype=np.float32)
    for k in (1_001, 60_001, 3_600_001, 35_999_999):
        exact = k * dt
        print(f"{k:20d} | {abs(float(acc[k - 1]) - exact):33.3g} | "
              f"{abs(float(np.float32(k * dt)) - exact):23.3g}")


if __name__ == "__main__":
    main()
