"""``synth deploy-test``: the plant process and one node process per agent over Cyclone DDS on
the loopback interface, compared sample by sample with the host's sampled run.

Lock-step (the default) runs in virtual time: each sample waits for every message of that
sample, so the processes compute exactly what the host's sampled run computes (the nodes run
the package's ``step()``, the plant runs CasADi's C of the host's plant step) and u agrees to
the last bits in double. ``free_run`` runs the same processes on the wall clock with best-effort
delivery, for people to watch: the values then differ from the host's by the real latencies,
which are reported per input.

Every process started here is ended on success, on failure, on Ctrl-C and SIGTERM: they run in
their own process groups, which are killed in a ``finally``; after SIGKILL of synth, by the
run's watchdog (synth.watchdog), which also removes the run's temporary folder.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import shutil
import signal
import subprocess
import time
from pathlib import Path

import casadi as ca
import numpy as np

from synth.analysis.bounds import guaranteed_bounds
from synth.atomic import probe, staged_write
from synth.compose import require
from synth.emit.build import compiler, make
from synth.emit.nodes import check_ros2_namespace, require_dds
from synth.emit.package import render
from synth.errors import GenerationError, OutputError, SpecError, SynthError
from synth.law.backstepping import derive, reference_function
from synth.mcap_log import write_mcap
from synth.nodes.deploy_record import deploy_signals
from synth.nodes.deploy_result import TRANSPORT, AgentAgreement, DeployResult, format_deploy
from synth.nodes.deploy_trigger import host_run, packets, trigger_args, triggered_network
from synth.nodes.plant import write_plant
from synth.safe_read import read_json
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.options import check_horizon, check_mcap, check_sample_period, check_sampling
from synth.simulate.sampled import THIN_ABOVE, integrate_sampled
from synth.simulate.signals import summarize, trajectory_signals
from synth.spec.model import Design, as_design, load_spec
from synth.status import OK
from synth.watchdog import Watchdog, run_folder

MAX_SAMPLES = THIN_ABOVE        # every sample of the host run is kept, to compare them all
DOMAINS = range(1, 200)         # a random DDS domain per run, to spread the discovery traffic
# ... and a random token: the run's own DDS partition and the mark of its every sample, so that
# two runs never meet even on one domain (1 in 199 did), and a foreign writer's samples are dropped.
# Unicast discovery on lo only: multicast is off and 127.0.0.1 the one peer (Cyclone 0.10).
DDS_CONFIG = ("<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/>"
              "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
              "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>{maxp}"
              "</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery>"
              "</Domain></CycloneDDS>")


def _reference(design: Design):
    """``leader: input``: the reference Function the host's compiled loop prints (so the plant
    process publishes the very bits the host feeds its pinned agents); None for an expression."""
    if not design.leader_input:
        return None
    ts = ca.SX.sym("t")             # built as synth.simulate.sampled_c.plant_functions builds it
    return ca.Function("synth_plant_reference", [ts], [reference_function(design)(ts)])


def _hex(values) -> str:
    return ",".join(float(v).hex() for v in values)


def _run_ids() -> tuple[int, str]:
    """A run's DDS domain and its token (16 hex digits: the partition synth-<token>)."""
    return secrets.choice(DOMAINS), secrets.token_hex(8)


def _samples(Ts: float, T: float) -> int:
    K = int(math.floor(T / Ts + 1e-9))
    if K < 1:
        raise SpecError(f"the horizon {T:g} s is shorter than one sample of {Ts:g} s", field="--horizon")
    if K > MAX_SAMPLES:
        raise SpecError(f"{K} samples exceed deploy-test's cap of {MAX_SAMPLES} (it keeps every sample of the "
                        f"host run to compare them); use a horizon of at most {MAX_SAMPLES * Ts:.3g} s",
                        field="--horizon")
    return K


LOG_STREAMS = ("out", "err")


def _own_names(folder: Path) -> set[str] | None:
    """The files deploy-test writes into ``folder`` by its summary.json: the summary and each
    process's two logs (the plant and the agents it names); None when there is no summary that
    deploy-test wrote (bounded: a huge, deep or special summary.json is not one it wrote)."""
    try:
        summary = read_json(folder / "summary.json", max_bytes=1 << 20, max_depth=8)
    except (OSError, ValueError):     # SpecError is a ValueError
        return None
    if not (isinstance(summary, dict) and summary.get("transport") == TRANSPORT
            and isinstance(summary.get("agents"), dict)):
        return None
    procs = ["plant", *(str(a) for a in summary["agents"])]
    mcap = {f"{summary['case']}.mcap"} if isinstance(summary.get("case"), str) else set()
    return {"summary.json"} | mcap | {f"{p}_{s}.log" for p in procs for s in LOG_STREAMS}


def _is_own(folder: Path) -> bool:
    """True when ``folder`` holds only what deploy-test wrote there: the files its summary.json
    names (never a user's other .log file), or nothing (a staging folder before the summary)."""
    entries = list(Path(folder).iterdir())
    if not entries:
        return True
    own = _own_names(Path(folder))
    return own is not None and all(e.is_file() and not e.is_symlink() and e.name in own for e in entries)


def _check_out(out: Path) -> None:
    probe(out)
    if out.is_symlink():
        raise OutputError(f"{out} is a symbolic link; pass the folder it points to, or another --out")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} exists and is not a folder; choose another --out")
    if out.exists() and any(out.iterdir()) and not _is_own(out):
        raise OutputError(f"{out} holds files that synth deploy-test did not write; synth never deletes them: "
                          "move them away or choose another --out")


def _kill_all(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass


def _run_processes(cmds: list[tuple[str, list[str]]], env: dict, logs: Path, deadline: float,
                   dog: Watchdog) -> None:
    """Start every command in its own process group (named to the watchdog), wait for all, end them
    all in any case."""
    procs: list[subprocess.Popen] = []
    try:
        for name, cmd in cmds:
            with open(logs / f"{name}.out", "wb") as out, open(logs / f"{name}.err", "wb") as err:
                procs.append(subprocess.Popen(cmd, stdout=out, stderr=err, env=env, start_new_session=True,
                                              stdin=subprocess.DEVNULL))
            dog.started(procs[-1].pid)
        while True:
            codes = [p.poll() for p in procs]
            failed = [(cmds[i][0], c) for i, c in enumerate(codes) if c not in (None, 0)]
            if failed:
                name, code = failed[0]
                tail = _last_line(logs / f"{name}.err")
                raise GenerationError(f"the {name} process exited with status {code}: {tail[0]}")
            if all(c == 0 for c in codes):
                return
            if time.monotonic() > deadline:
                raise GenerationError("the deploy-test processes did not finish in time; they were stopped")
            time.sleep(0.01)
    finally:
        _kill_all(procs)


def _last_line(path: Path, window: int = 4096) -> list[str]:
    """The last line of a process's log (in a one-item list), read from its end only: a log has no
    size limit."""
    with open(path, "rb") as fh:
        fh.seek(max(0, fh.seek(0, os.SEEK_END) - window))
        text = fh.read().decode(errors="replace")
    return text.strip().splitlines()[-1:] or [""]


def _dropped(text: str) -> tuple[tuple[str, int], ...]:
    return tuple((f[1], int(f[2])) for f in (line.split() for line in text.splitlines())
                 if len(f) == 3 and f[0] == "dropped")


def _parse_node(text: str, n: int, d: int):
    rows, delays, wall = [], [], None
    for line in text.splitlines():
        f = line.split()
        if not f or f[0] in ("dropped", "sent"):
            continue
        if f[0] == "delay":
            delays.append((f[1], int(f[2]), float.fromhex(f[3]), float.fromhex(f[4])))
        elif f[0] == "wall":
            wall = float.fromhex(f[1])
        else:
            rows.append((int(f[0]), int(f[1]), [float.fromhex(v) for v in f[2:]]))
    return rows, tuple(delays), wall


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    if a.size == 0:
        return 0.0
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


# long: the run in order: check, build in a temporary folder, start and reap the processes, compare with the host.
def deploy_test(plant: str | Path | Design, case: str, sample_period: float, horizon: float, *,
                order: int | None = None, out: str | Path | None = None, free_run: bool = False,
                timeout: float = 60.0, mcap: bool = False, ros2: bool = False,
                ros2_namespace: str | None = None, listeners: int = 0) -> DeployResult:
    """Run the agents as processes over Cyclone DDS and compare them with the host.

    Parameters
    ----------
    plant : str, Path or Design
        The spec (with a ``simulation:`` section).
    case : str
        The simulation case.
    sample_period : float
        Ts, every agent's period.
    horizon : float
        Seconds of virtual time; the run takes floor(horizon / Ts) samples.
    order : int, optional
        The system order, when the spec leaves it open.
    out : str or Path, optional
        A folder for ``summary.json`` and the processes' logs (written atomically).
    free_run : bool
        Run on the wall clock with best-effort delivery instead of in lock-step.
    timeout : float
        Seconds any one wait of a process may take before it gives up (exit 3).
    mcap : bool
        Also write what the processes logged as ``<case>.mcap`` into ``out``
        (:mod:`synth.nodes.deploy_record`).
    ros2 : bool
        The nodes and the plant speak as ROS 2 nodes (topics /<namespace>/<agent>/state ...), in
        namespace ``ros2_namespace`` (default: the plant's name).
    listeners : int
        Further readers of every node's topic (a ROS 2 subscriber, say) that each node waits for
        before its first sample, so that they miss none.

    Returns
    -------
    DeployResult
        Agreement per agent, wall time per sample, and in free-run the measured delays.
    """
    check_sample_period(sample_period)
    check_horizon(horizon, "--horizon")
    check_sampling(sample_period, horizon)      # Ts <= horizon, and the samples within their cap
    if not (math.isfinite(timeout) and timeout > 0):
        raise SpecError(f"the timeout must be a positive number of seconds, not {timeout!r}", field="--timeout")
    K = _samples(sample_period, horizon)
    if mcap:
        check_mcap(Path(out) if out is not None else None)
    if out is not None:
        _check_out(Path(out))
    design = as_design(load_spec(plant) if isinstance(plant, (str, Path)) else plant, order)
    require("deploy-test", design, sample_period=float(sample_period), mcap=mcap,
            ros2=ros2)     # what composes (synth.compose)
    namespace = check_ros2_namespace(ros2_namespace or design.name) if ros2 else None
    net = triggered_network(design)     # a trigger alone: the nodes decide, the plant relays what was sent
    if net is not None and free_run:
        raise SpecError("deploy-test --free-run does not combine with simulation.network.trigger: the free-running "
                        "nodes read their neighbours' own topics and hold no sent value; run it in lock-step "
                        "(drop --free-run)", path=design.source, field="--free-run")
    if not (isinstance(listeners, int) and 0 <= listeners <= 64):
        raise SpecError(f"listeners must be 0 to 64, not {listeners!r}", field="listeners")
    law = derive(design)
    cl = build_closed_loop(law, case)
    if compiler() is None or shutil.which("make") is None:
        raise GenerationError("deploy-test needs a C compiler and make (Debian: gcc, make)")
    require_dds()
    names = tuple(a.name for a in design.agents)
    P, n = design.name, law.n
    has_chi = all(a.has_chi for a in law.agents)
    L = cl.layout
    with run_folder("synth-deploy-") as (tmp, dog):
        pkg, logs = tmp / "pkg", tmp / "logs"
        pkg.mkdir()
        logs.mkdir()
        for name, text in render(law, "double", node="dds", ros2=namespace).files.items():
            (pkg / name).parent.mkdir(parents=True, exist_ok=True)
            (pkg / name).write_text(text, encoding="utf-8")
        make(pkg, "nodes", extra=("-j2",))
        prog = write_plant(pkg, P, design.source, case, names, n, cl, sample_period,
                           reference=_reference(design), pinned=sum(bool(a.y0_input) for a in law.agents),
                           neighbors=tuple(tuple(a.neighbors) for a in law.agents), ros2=namespace)
        cc = compiler()
        assert cc is not None
        build = subprocess.run([cc, "-O2", "-std=c99", "-o", str(pkg / "build" / f"{P}_plant"), prog.main.name,
                                prog.function.name, f"{P}_node_common.c", "-lddsc", "-lm"],
                               cwd=pkg, capture_output=True, text=True)
        if build.returncode != 0:
            raise GenerationError(f"the plant process does not compile:\n{build.stderr.strip()[-2000:]}")
        domain, token = _run_ids()
        env = {**os.environ, "CYCLONEDDS_URI": DDS_CONFIG.format(maxp=len(names) + 10),
               "SYNTH_DEPLOY_PARENT": str(os.getpid())}
        common = ["--domain", str(domain), "--run", token, "--samples", str(K), "--period", float(sample_period).hex(),
                  "--timeout", repr(float(timeout))] + (["--free-run"] if free_run else [])
        listen = ["--listeners", str(listeners)] if listeners else []
        x0 = cl.x0
        states0 = []
        cmds = [("plant", [str(pkg / "build" / f"{P}_plant"), *common, "--state",
                           _hex(np.concatenate([x0[L.x(i)] for i in range(L.N)]))])]
        trig = trigger_args(net, law) if net is not None else [[] for _ in names]
        for i, a in enumerate(design.agents):
            st = np.concatenate([x0[L.yhat(i)], x0[L.theta_hat(i)], [x0[L.chi(i)]] if has_chi else [], x0[L.w(i)]])
            states0.append(st)
            cmds.append((a.name, [str(pkg / "build" / f"{P}_{a.name}_node"), *common, *listen, *trig[i], "--state",
                                   _hex(st)]))
        budget = 30.0 + 3 * timeout + (K * sample_period * 2 if free_run else K * 0.05)
        _run_processes(cmds, env, logs, time.monotonic() + budget, dog)
        texts = {name: (logs / f"{name}.out").read_text(encoding="utf-8") for name, _ in cmds}
        # The host's sampled run of the same case, through the same package's C.
        be = CBackend(law)
        grid = np.linspace(0.0, K * sample_period, K + 1)
        bounds = guaranteed_bounds(design)
        if net is None:
            run = integrate_sampled(design, law, cl, be, names, K * sample_period, sample_period, grid)
        else:       # the networked loop, whose u is the one applied (it read the values held)
            run, u_tab, cmd_tab, host_edges = host_run(law, cl, be, names, K, sample_period, grid, net, lambda t, y: (
                summarize(names, trajectory_signals(design, law, cl, bounds, t, y, be), t)))
        sig = trajectory_signals(design, law, cl, bounds, run.t, run.y, be)
        if net is not None:
            sig = {**sig, "u": u_tab, "u_command": cmd_tab}
        plant_rows = [[float.fromhex(v) for v in line.split()[1:]] for line in texts["plant"].splitlines()
                      if line.strip() and line.split()[0].isdigit()]
        agents = []
        walls = []
        node_rows = []
        for i, a in enumerate(design.agents):
            rows, delays, wall = _parse_node(texts[a.name], n, a.d)
            node_rows.append(rows)
            if wall is not None:
                walls.append(wall)
            m = min(len(rows), len(run.t) - 1)
            u_node = np.array([r[2][0] for r in rows[:m]])
            u_host = np.asarray(sig["u"][:m, i], dtype=float)
            q_host = np.concatenate([run.y[1:m + 1, L.yhat(i)], run.y[1:m + 1, L.theta_hat(i)]]
                                    + ([run.y[1:m + 1, L.chi(i)][:, None]] if has_chi else [])
                                    + [run.y[1:m + 1, L.w(i)]], axis=1)
            # the host's width: a node that ran no sample the host kept has no row to tell it
            q_node = np.array([r[2][1:] for r in rows[:m]]).reshape(m, q_host.shape[1])
            mx = min(m, len(plant_rows))
            x_node = np.array([r[i * n:(i + 1) * n] for r in plant_rows[:mx]]).reshape(mx, n)
            x_host = run.y[1:mx + 1, L.x(i)]
            lim = design.u_max_of(i)
            agents.append(AgentAgreement(
                name=a.name, samples=len(rows),
                max_du=float(np.max(np.abs(u_node - u_host))) if m else math.inf,
                max_rel_du=_rel(u_node, u_host) if m else math.inf,
                max_dstate=_rel(q_node, q_host), max_dx=_rel(x_node, x_host), delays=delays,
                peak_u=float(np.max(np.abs(u_node))) if m else 0.0,
                u_saturated_fraction=float(np.mean(np.abs(u_node) >= lim)) if m and lim is not None else 0.0,
                peak_u_command=float(np.max(np.abs(sig["u_command"][:m, i]))) if m else 0.0,
                first_fault=next(((k, st) for k, st, _v in rows if st != OK), None),
                status=rows[-1][1] if rows else None, dropped=_dropped(texts[a.name])))
        result = DeployResult(design=P, case=case, sample_period=float(sample_period), horizon=float(horizon),
                              samples=K, processes=len(cmds), free_run=free_run,
                              wall_per_sample=(max(walls) / K) if walls else math.nan, agents=tuple(agents),
                              host_failure=run.failure.message if run.failure is not None else None,
                              plant_dropped=_dropped(texts["plant"]),
                              packets=packets(names, law, texts, host_edges) if net is not None else ())
        if out is not None:
            signals = None
            if mcap:
                widths = [(L.yhat(i).stop - L.yhat(i).start, law.agents[i].d, int(has_chi),
                           L.w(i).stop - L.w(i).start) for i in range(L.N)]
                signals = deploy_signals(names, float(sample_period), [x0[L.x(i)] for i in range(L.N)], states0,
                                         widths, node_rows, plant_rows, n)
            _write(Path(out), result, logs, signals)
    return result


def _write(out: Path, result: DeployResult, logs: Path, signals=None) -> None:
    with staged_write(out, _is_own, lambda: _check_out(out),
                      "wrote {target}, but files that synth did not write appeared in the previous folder "
                      "while it ran; they are kept in {kept}") as tmp:
        (tmp / "summary.json").write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
        for f in sorted(logs.iterdir()):
            (tmp / f"{f.stem}_{f.suffix[1:]}.log").write_bytes(f.read_bytes())
        if signals is not None:
            write_mcap(tmp / f"{result.case}.mcap", signals, metadata={
                "command": "deploy-test", "design": result.design, "case": result.case,
                "sample_period": repr(result.sample_period), "mode": "free-run" if result.free_run else "lock-step"})


__all__ = ["AgentAgreement", "DeployResult", "SynthError", "deploy_test", "format_deploy"]
