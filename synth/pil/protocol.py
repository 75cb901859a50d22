"""The lock-step text protocol between the host and the PIL target (see templates/pil/main.c.j2).

Every real travels as its IEEE-754 bit pattern in hex (8 digits for float, 16 for double),
so the host sends exactly the value the target computes with and reads back exactly what
the target computed: the comparison with the host build measures the arithmetic, not the
transport. With ``leader: input`` each request also carries the reference (y0, y0', ...,
y0^(n)) at t, right after dt, for the pinned agents; with an expression leader the line is
as before. A law with its own states (``w``, e.g. command-filtered) sends them after chi and gets
them back, advanced, at the end of each agent's reply. With an event trigger the reply ends with
each edge's packets sent and samples asked since the case began (two decimals per edge).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _dtypes(precision: str) -> tuple[type, type, int]:
    return (np.float32, np.uint32, 8) if precision == "float" else (np.float64, np.uint64, 16)


def encode_sample(precision: str, t: float, dt: float, x: np.ndarray, yhat: np.ndarray,
                  theta_hat: np.ndarray, chi: np.ndarray, y0: np.ndarray | None = None,
                  w: np.ndarray | None = None) -> bytes:
    """One request line: ``S t dt``, then y0[0..n] if given (``leader: input``), then per
    agent x, yhat, theta_hat (d_max), chi and, for a law with its own states, w (N x nw)."""
    real, uint, digits = _dtypes(precision)
    N = x.shape[0]
    own = [np.asarray(w, float).reshape(N, -1)] if w is not None else []
    rows = np.concatenate([np.asarray(x, float).reshape(N, -1), np.asarray(yhat, float).reshape(N, -1),
                           np.asarray(theta_hat, float).reshape(N, -1), np.asarray(chi, float).reshape(N, 1),
                           *own], axis=1).ravel()
    head = [t, dt] if y0 is None else [t, dt, *np.asarray(y0, float).ravel()]
    vals: np.ndarray = np.concatenate([head, rows]).astype(real).view(uint)
    return ("S " + " ".join(f"{int(v):0{digits}x}" for v in vals) + "\n").encode("ascii")


@dataclass(frozen=True)
class SampleReply:
    """The target's answer for one sample, agent by agent (arrays of length N, or N x k)."""
    status: np.ndarray
    ticks: np.ndarray
    u: np.ndarray
    yhat: np.ndarray
    theta_hat: np.ndarray
    chi: np.ndarray
    zeta_filter: np.ndarray
    zeta_track: np.ndarray
    w: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))     # N x nw, advanced
    packets: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))  # per edge: sent, asked


def decode_reply(precision: str, line: str, n: int, n_agents: int, d_max: int, nw: int = 0,
                 n_edges: int = 0) -> SampleReply:
    """Parse one ``R ...`` line (``nw``: the law's own states per agent; ``n_edges``: an event
    trigger's edges, whose packets sent and samples asked since the case began end the line);
    ValueError on a malformed one."""
    real, uint, _ = _dtypes(precision)
    f = line.split()
    per = 2 + 1 + n + d_max + 3 + nw
    if not f or f[0] != "R" or len(f) != 1 + n_agents * per + 2 * n_edges:
        raise ValueError(f"malformed reply: {line[:80]!r}")
    packets = np.array([int(v) for v in f[1 + n_agents * per:]], dtype=int).reshape(n_edges, 2)
    a = np.array(f[1:1 + n_agents * per], dtype=object).reshape(n_agents, per)
    st = a[:, 0].astype(int)
    ticks = a[:, 1].astype(int)
    vals = np.array([[int(v, 16) for v in row] for row in a[:, 2:]], dtype=uint).view(real).astype(float)
    return SampleReply(status=st, ticks=ticks, u=vals[:, 0], yhat=vals[:, 1:1 + n],
                       theta_hat=vals[:, 1 + n:1 + n + d_max], chi=vals[:, 1 + n + d_max],
                       zeta_filter=vals[:, 2 + n + d_max], zeta_track=vals[:, 3 + n + d_max],
                       w=vals[:, 4 + n + d_max:], packets=packets)
