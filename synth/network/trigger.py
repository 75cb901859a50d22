"""The event trigger of an out-edge, as the host's networked loop runs it: the generated C's
``<P>_<agent>_trigger`` (templates/c/agent.c.j2) through ctypes, with the edge's trigger state
held here, so the loop decides on the very code a board runs (the rule: synth.spec.trigger)."""

from __future__ import annotations

import ctypes
import functools

import numpy as np

from synth.errors import SimulationError
from synth.spec.trigger import Trigger
from synth.status import DESCRIPTIONS, OK


@functools.cache     # one class per layout: a library function's argtypes name it
def structs(real, n: int) -> tuple[type[ctypes.Structure], type[ctypes.Structure]]:
    """``<P>_trigger_params`` and ``<P>_trigger_state`` of the header, for a real type and order n."""
    class Params(ctypes.Structure):
        _fields_ = [("rule", ctypes.c_int), ("threshold", real), ("sigma", real), ("floor", real),
                    ("beta", real), ("theta", real), ("dwell", real)]

    class State(ctypes.Structure):
        _fields_ = [("y_sent", real * n), ("t_sent", real), ("eta", real)]

    return Params, State


class EdgeTrigger:
    """One out-edge's trigger: its rule, its state (the last value sent, when, and eta)."""

    def __init__(self, lib, function: str, real, n: int, trigger: Trigger, y0: np.ndarray) -> None:
        Params, State = structs(real, n)
        self.trigger = trigger
        self.fn = getattr(lib, function)
        self.fn.restype = ctypes.c_int
        self.fn.argtypes = [ctypes.POINTER(Params), real, real, ctypes.POINTER(real), real, ctypes.POINTER(State),
                            ctypes.POINTER(ctypes.c_int)]
        self.params = Params(trigger.code, trigger.threshold, trigger.sigma, trigger.floor, trigger.beta,
                             trigger.theta, trigger.dwell)
        self.state = State()
        self.state.y_sent[:] = [float(v) for v in y0]
        self.state.t_sent, self.state.eta = 0.0, trigger.eta0
        self.y = (real * n)()
        self.send = ctypes.c_int(0)
        self._args = (ctypes.byref(self.params), ctypes.byref(self.state), ctypes.byref(self.send))

    def __call__(self, t: float, dt: float, y: np.ndarray, zbar: float) -> bool:
        """Whether to send y at the sample at t (then y is the edge's last value sent)."""
        self.y[:] = [float(v) for v in y]
        p, s, send = self._args
        st = self.fn(p, t, dt, self.y, zbar, s, send)
        if st != OK:
            raise SimulationError(f"the trigger reported {DESCRIPTIONS.get(st, st)} at t = {t:.6g} s")
        return bool(self.send.value)

    @property
    def y_sent(self) -> np.ndarray:
        return np.array(self.state.y_sent[:], dtype=float)
