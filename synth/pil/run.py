"""Processor-in-the-loop: the closed loop with every agent's ``step()`` running on an
emulated Cortex-M4 (QEMU mps2-an386), the plants on the host.

:class:`PilTarget` owns the QEMU child: it boots the image, exchanges one line per sample
(:mod:`synth.pil.protocol`) under a per-sample timeout, and always ends the child (error,
Ctrl-C, normal end): no zombie is left. :class:`PilBackend` plugs the target into the
sampled loop of :mod:`synth.simulate.sampled` through ``step_network``, the same entry the
host C backend offers, so the PIL run and the host run are the same loop with a different
``step``. The host build of the same precision supplies the signals recomputed for the
figures (filter and control at the recorded states); the u, status and states that drive
the loop are the target's.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synth.errors import SimulationError
from synth.pil.build import QEMU, PilImage, require_tool
from synth.pil.protocol import SampleReply, decode_reply, encode_sample
from synth.simulate.adapters.c_runtime import CBackend
from synth.status import DESCRIPTIONS, OK

#: mps2-an386's SysTick runs on the 25 MHz system clock (QEMU hw/arm/mps2.c); with
#: ``-icount shift=0`` one instruction is one virtual nanosecond, so one tick is 40 instructions.
SYSCLK_HZ = 25_000_000
INSTRUCTIONS_PER_TICK = 1_000_000_000 // SYSCLK_HZ


class PilTargetError(SimulationError):
    """The PIL target stopped answering (fault, hang, exit) or answered nonsense."""


def qemu_command(elf: Path) -> list[str]:
    """The QEMU command line for ``elf``.

    ``-display none -serial none -monitor none`` rather than ``-nographic``: -nographic puts
    the monitor on stdio, where it would read the target's input. Semihosting with
    ``target=native`` opens the host's /dev/stdin and /dev/stdout for the target.

    Parameters
    ----------
    elf : Path
        The image to boot.

    Returns
    -------
    list of str
        The argv.
    """
    return [require_tool(QEMU), "-M", "mps2-an386", "-display", "none", "-serial", "none", "-monitor", "none",
            "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel", str(elf)]


class PilTarget:
    """One QEMU process running a PIL image; use as a context manager."""

    def __init__(self, image: PilImage, *, timeout: float = 10.0, boot_timeout: float = 60.0,
                 started: Callable[[int], None] | None = None) -> None:
        self.image = image
        self.timeout = float(timeout)
        self._err = tempfile.TemporaryFile()
        # Its own process group, ended as a whole: a qemu-system-arm that is a wrapper script
        # (seen with a silent one) kept its real QEMU running after the wrapper was killed.
        # A killed synth's watchdog ends that group (``started`` names it to the watchdog).
        self._buf = b""
        self._sel = selectors.DefaultSelector()
        self.samples = 0
        self.last_status = "none (no sample answered yet)"
        self.proc = subprocess.Popen(qemu_command(image.elf), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._err, cwd=image.elf.parent, process_group=0)
        try:
            # inside the try: a Ctrl-C while the watchdog is told still ends QEMU's group
            if started is not None:
                started(self.proc.pid)
            assert self.proc.stdout is not None
            self._sel.register(self.proc.stdout, selectors.EVENT_READ)
            line = self._readline(boot_timeout, "boot")
            expect = f"READY {image.n} {image.n_agents} {8 if image.precision == 'float' else 16}"
            expect += f" {image.y0_len}" if image.y0_len else ""
            if line != expect:
                raise PilTargetError(f"the PIL target answered {line[:60]!r} at boot, not {expect!r}")
        except BaseException:
            self.close()
            raise

    # -- process
    def close(self) -> None:
        """End the child: ask it to quit, then kill it; always reaps it."""
        p = self.proc
        if p.poll() is None:
            try:
                assert p.stdin is not None
                p.stdin.write(b"Q\n")
                p.stdin.flush()
                p.wait(timeout=2.0)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                pass
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)     # unreaped, so the group is still QEMU's
            except OSError:
                p.kill()
        p.wait()
        for f in (p.stdin, p.stdout):
            try:
                if f is not None:
                    f.close()
            except OSError:
                pass
        self._sel.close()
        self._err.close()

    def __enter__(self) -> PilTarget:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _stderr_tail(self) -> str:
        try:
            self._err.seek(0)
            text = self._err.read().decode("utf-8", "replace").strip().splitlines()
        except (OSError, ValueError):
            return ""
        return f" (qemu: {text[-1][:160]})" if text else ""

    def _readline(self, timeout: float, what: str) -> str:
        deadline = time.monotonic() + timeout
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not self._sel.select(left):
                raise PilTargetError(f"the PIL target stopped answering at {what}: no reply within {timeout:g} s "
                                     f"(last status: {self.last_status}); QEMU was ended")
            chunk = os.read(fd, 65536)
            if not chunk:
                rc = self.proc.wait()
                raise PilTargetError(f"the PIL target exited (code {rc}) at {what} (last status: "
                                     f"{self.last_status}){self._stderr_tail()}")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        text = line.decode("ascii", "replace").strip()
        if text.startswith("FAULT"):
            cfsr = text.split()[1] if len(text.split()) > 1 else "?"
            raise PilTargetError(f"the PIL target took a hard fault at {what} (CFSR = 0x{cfsr}; last status: "
                                 f"{self.last_status}); QEMU was ended")
        return text

    # -- one sample
    def step(self, t: float, dt: float, x, yhat, theta_hat, chi, y0=None, w=None) -> SampleReply:
        """Send one sample's inputs for every agent (and, with ``leader: input``, the
        reference y0[0..n] at t for the pinned agents); the target's reply."""
        what = f"sample {self.samples} (t = {t:.6g} s)"
        if (0 if y0 is None else np.size(y0)) != self.image.y0_len:
            raise ValueError(f"the PIL image takes {self.image.y0_len} reference values per sample, "
                             f"not {0 if y0 is None else np.size(y0)}")
        req = encode_sample(self.image.precision, t, dt, np.asarray(x), np.asarray(yhat),
                            np.asarray(theta_hat), np.asarray(chi), y0, w)
        try:
            assert self.proc.stdin is not None
            self.proc.stdin.write(req)
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            raise PilTargetError(f"the PIL target is gone at {what} (last status: {self.last_status})"
                                 f"{self._stderr_tail()}") from None
        line = self._readline(self.timeout, what)
        try:
            r = decode_reply(self.image.precision, line, self.image.n, self.image.n_agents, self.image.d_max,
                             self.image.nw, self.image.n_edges)
        except ValueError as exc:
            raise PilTargetError(f"the PIL target's reply at {what} is malformed: {exc}") from None
        bad = [int(s) for s in r.status if s != OK]
        self.last_status = (f"{DESCRIPTIONS.get(bad[0], bad[0])} at t = {t:.6g} s" if bad
                            else f"ok at t = {t:.6g} s")
        self.samples += 1
        return r


@dataclass
class StepLog:
    """Every sample of one run as the loop saw it: the inputs (the state at t_k) and the
    answer. Split into cases where t restarts at 0."""
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    yhat: list = field(default_factory=list)
    theta_hat: list = field(default_factory=list)
    chi: list = field(default_factory=list)
    u: list = field(default_factory=list)
    status: list = field(default_factory=list)
    zeta_filter: list = field(default_factory=list)
    zeta_track: list = field(default_factory=list)
    ticks: list = field(default_factory=list)

    def add(self, t, x, yhat, theta_hat, chi, status, u, zf, zt, ticks=None) -> None:
        self.t.append(float(t))
        self.x.append(np.array(x, dtype=float))
        self.yhat.append(np.array(yhat, dtype=float))
        self.theta_hat.append(np.array(theta_hat, dtype=float))
        self.chi.append(np.array(chi, dtype=float))
        self.status.append(np.array(status, dtype=int))
        self.u.append(np.array(u, dtype=float))
        self.zeta_filter.append(np.array(zf, dtype=float))
        self.zeta_track.append(np.array(zt, dtype=float))
        if ticks is not None:
            self.ticks.append(np.array(ticks, dtype=int))

    def cases(self) -> list[dict[str, np.ndarray]]:
        """The log split at every restart of t, as arrays (samples first)."""
        starts = [k for k, t in enumerate(self.t) if t == 0.0] or [0]
        out = []
        for a, b in zip(starts, [*starts[1:], len(self.t)]):
            d = {k: np.array(getattr(self, k)[a:b]) for k in
                 ("t", "x", "yhat", "theta_hat", "chi", "u", "status", "zeta_filter", "zeta_track")}
            d["ticks"] = np.array(self.ticks[a:b]) if self.ticks else np.zeros((0, 0), dtype=int)
            out.append(d)
        return out


class _LoggedBackend:
    """The host C backend with every ``step_network`` call logged; the PIL backend's base."""
    name = "c"

    def __init__(self, host: CBackend) -> None:
        self.host = host
        self.log = StepLog()

    def filter(self, i, t, yhat, y_nbr):
        return self.host.filter(i, t, yhat, y_nbr)

    def control(self, i, t, x, yhat, theta_hat, chi, nu, w=None):
        return self.host.control(i, t, x, yhat, theta_hat, chi, nu, w)

    def network(self, t, x, yhat, theta_hat, chi, w=None):
        return self.host.network(t, x, yhat, theta_hat, chi, w)

    def step_network(self, t, dt, x, yhat, theta_hat, chi, w=None):
        r = self.host.step_network(t, dt, x, yhat, theta_hat, chi, w)
        self.log.add(t, x, yhat, theta_hat, chi, r[0], r[1], r[5], r[6])
        return r


class HostBackend(_LoggedBackend):
    """The host build (of the PIL run's precision), logged: the reference of the comparison."""


class PilBackend(_LoggedBackend):
    """Every agent's ``step()`` on the PIL target; filter/control (for the recomputed
    signals of the figures) from the host build of the same precision. With ``leader:
    input`` each sample also sends the reference the host build is fed at t."""
    name = "pil"

    def __init__(self, host: CBackend, target: PilTarget, on_target: np.ndarray | None = None) -> None:
        super().__init__(host)
        self.target = target
        self.on_target = on_target          # bool per agent; None: every agent on the target
        self.packets: list[np.ndarray] = []     # an event trigger: per case, its last reply's (sent, asked) per edge

    def step_network(self, t, dt, x, yhat, theta_hat, chi, w=None):
        # leader: input: the y0 the host build is fed at t (simulation.reference), same bits
        r = self.target.step(t, dt, x, yhat, theta_hat, chi, self.host.reference(t), w)
        if r.packets.size:
            if t == 0.0 or not self.packets:        # a case begins (the log splits there too)
                self.packets.append(r.packets)
            self.packets[-1] = r.packets
        out = [r.status, r.u, r.yhat, r.theta_hat, r.chi, r.zeta_filter, r.zeta_track]
        if w is not None:                   # a law's own states, advanced on the target
            out.append(r.w)
        if self.on_target is not None and not self.on_target.all():
            # The agents left on the host take the host build's step; the image does not link
            # them (its reply holds a placeholder for each, synth.pil.build.render_harness).
            h = self.host.step_network(t, dt, x, yhat, theta_hat, chi, w)
            m = ~self.on_target
            for k in range(len(out)):
                out[k] = np.array(out[k], copy=True)
                out[k][m] = h[k][m]
        self.log.add(t, x, yhat, theta_hat, chi, out[0], out[1], out[5], out[6], r.ticks)
        return tuple(out)
