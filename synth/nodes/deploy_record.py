"""What the processes of ``synth deploy-test`` logged, as MCAP signals (:mod:`synth.mcap_log`).

A node's row of sample k is its status and the u it published at t_k = k Ts, and its controller
state after the step, which holds from t_{k+1}; the plant process's row k is x after the sample,
at t_{k+1}. So u and status are stamped at t_k, the states at t_{k+1} after their initial value at
0: the same instants as the rows of ``synth simulate --sample-period``'s record.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from synth.mcap_log import Signal, signal


def deploy_signals(names: Sequence[str], Ts: float, x0: Sequence[np.ndarray], state0: Sequence[np.ndarray],
                   widths: Sequence[tuple[int, int, int, int]], node_rows: Sequence[list],
                   plant_rows: list[list[float]], n: int) -> list[Signal]:
    """The signals of one deploy-test run.

    ``x0[i]`` and ``state0[i]`` are agent i's initial plant and controller states (the values
    its processes were started with), ``widths[i]`` the lengths of yhat, theta_hat, chi (0 or 1)
    and w in its controller state, ``node_rows[i]`` its node's parsed rows ``(k, status, [u,
    state...])``, and ``plant_rows`` the plant process's rows of every agent's x.
    """
    out = []
    xs = np.array([r[:len(names) * n] for r in plant_rows], dtype=float).reshape(len(plant_rows), -1)
    tx = Ts * np.arange(len(plant_rows) + 1)
    for i, nm in enumerate(names):
        rows = node_rows[i]
        k = np.array([r[0] for r in rows], dtype=np.int64)
        out.append(signal(f"/{nm}/u", "u", k * Ts, np.array([r[2][0] for r in rows], dtype=float)))
        out.append(signal(f"/{nm}/status", "status", k * Ts, np.array([r[1] for r in rows], dtype=np.int64)))
        x = np.vstack([np.asarray(x0[i], dtype=float)[None, :], xs[:, i * n:(i + 1) * n]])
        out.append(signal(f"/{nm}/x", "x", tx, x))
        q = np.vstack([np.asarray(state0[i], dtype=float)[None, :]]
                      + [np.array([r[2][1:] for r in rows], dtype=float).reshape(len(rows), -1)])
        tq = Ts * np.concatenate([[0], k + 1])
        start = 0
        for key, w in zip(("yhat_d", "thhat", "chi", "w"), widths[i]):
            if w:
                part = q[:, start:start + w]
                out.append(signal(f"/{nm}/{key}", key, tq, part[:, 0] if key == "chi" else part))
            start += w
    return out
