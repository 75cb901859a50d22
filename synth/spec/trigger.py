"""Event-triggered sending: ``simulation.network.trigger`` (and its per-agent and per-edge
overrides), parsed and validated.

At each of its samples an agent compares the filter states it would send, y = (yhat_i, ...,
yhat_i^(n-1)), with the last value it sent on the edge, y_s, and sends only when the rule says
so. With e = max_m |y^(m) - y_s^(m)| (the largest entry) and d = |zbar_i| (the disagreement
the agent's last step computed):

* ``{rule: fixed, threshold: E}``: send when e > E;
* ``{rule: relative, sigma: S, floor: E0}``: send when e > S d + E0;
* ``{rule: dynamic, sigma: S, floor: E0, beta: B, theta: TH, eta0: H0}``: Girard's (TAC 2015)
  internal variable eta >= 0, eta(0) = H0: send when eta + TH (S d + E0 - e) < 0, then
  eta <- max(0, eta + dt (-B eta + S d + E0 - e')) with e' the error after the decision (0
  when it sent). eta = 0 is the relative rule; a positive eta lets e pass S d + E0 for a while;

each with ``dwell: T`` (s, default 0): no packet within T of the last one (counted to the
nearest sample). A floor (threshold) of 0 without a dwell lets the rule send at every sample
once the agents agree, the sampled image of Zeno behaviour: refused.

The C of the rule is ``<P>_<agent>_trigger`` (templates/c/agent.c.j2); :mod:`synth.network.trigger`
calls it from the networked loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from synth.spec.checks import Ctx

RULES = ("fixed", "relative", "dynamic")
# the keys each rule takes (dwell and rule with every one)
RULE_KEYS = {"fixed": frozenset({"threshold"}), "relative": frozenset({"sigma", "floor"}),
             "dynamic": frozenset({"sigma", "floor", "beta", "theta", "eta0"})}
TRIGGER_KEYS = frozenset({"rule", "dwell"}).union(*RULE_KEYS.values())
RULE_CODES = {"fixed": 1, "relative": 2, "dynamic": 3}       # <P>_trigger_params.rule (0: periodic)


@dataclass(frozen=True)
class Trigger:
    """One edge's sending rule (see the module's text)."""
    rule: str
    threshold: float = 0.0
    sigma: float = 0.0
    floor: float = 0.0
    beta: float = 1.0
    theta: float = 1.0
    eta0: float = 0.0
    dwell: float = 0.0

    @property
    def code(self) -> int:
        return RULE_CODES[self.rule]

    def words(self) -> str:
        """The rule in a few words, for the console line."""
        body = {"fixed": f"threshold {self.threshold:g}",
                "relative": f"sigma {self.sigma:g}, floor {self.floor:g}",
                "dynamic": f"sigma {self.sigma:g}, floor {self.floor:g}, beta {self.beta:g}, theta {self.theta:g}"}
        return f"{self.rule} trigger ({body[self.rule]}{f', dwell {self.dwell:g} s' if self.dwell else ''})"


def _nonneg(ctx: Ctx, m: Any, key: str, field: str, default: float) -> float:
    if key not in m:
        return default
    x = float(ctx.number(m[key], f"{field}.{key}", m.lines.get(key)))
    if x < 0:
        raise ctx.error(f"{field}.{key}", f"must be at least 0, got {x!r}", m.lines.get(key))
    return x


def parse_trigger(ctx: Ctx, raw: Any, field: str, line: int | None) -> Trigger:
    """A ``trigger:`` mapping, with its one-line refusals (exit 2)."""
    m = ctx.mapping(raw, field, line)
    ctx.keys(m, field, frozenset({"rule"}), TRIGGER_KEYS)
    rule = m["rule"]
    if rule not in RULES:
        raise ctx.error(f"{field}.rule", f"unknown rule {rule!r}; use one of {', '.join(RULES)}", m.lines.get("rule"))
    extra = sorted(set(m) - {"rule", "dwell"} - RULE_KEYS[rule])
    if extra:
        raise ctx.error(f"{field}.{extra[0]}", f"rule {rule} takes {', '.join(sorted(RULE_KEYS[rule]))} and dwell; "
                        "drop this key", m.lines.get(extra[0]))
    dwell = _nonneg(ctx, m, "dwell", field, 0.0)
    if rule == "fixed":
        if "threshold" not in m:
            raise ctx.error(f"{field}.threshold", "rule fixed needs a threshold (the largest error held)", line)
        t = Trigger("fixed", threshold=_nonneg(ctx, m, "threshold", field, 0.0), dwell=dwell)
        level, name = t.threshold, "threshold"
    else:
        if "sigma" not in m:
            raise ctx.error(f"{field}.sigma", f"rule {rule} needs sigma (the error allowed per unit of "
                            "disagreement |zbar|)", line)
        vals = {k: _nonneg(ctx, m, k, field, d) for k, d in (("sigma", 0.0), ("floor", 0.0), ("eta0", 0.0))}
        if rule == "dynamic":
            for k in ("beta", "theta"):
                if k in m:
                    vals[k] = float(ctx.number(m[k], f"{field}.{k}", m.lines.get(k), positive=True))
        t = Trigger(rule, dwell=dwell, **vals)
        level, name = t.floor, "floor"
    if level == 0.0 and dwell == 0.0:
        raise ctx.error(f"{field}.{name}", f"a {name} of 0 with no dwell sends at every sample once the agents "
                        f"agree (Zeno behaviour); give {name} > 0 or dwell > 0", m.lines.get(name, line))
    return t
