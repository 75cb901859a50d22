"""Stage 3, emit: render a derived law into a package (C, header, wrapper, Makefile) and write
it atomically (:mod:`synth.emit.package`); build it (:mod:`synth.emit.build`); keep built
packages in a trusted cache (:mod:`synth.emit.cache`). Each target is a backend folder under
:mod:`synth.emit.backends`."""

from __future__ import annotations

from pathlib import Path

from synth.compose import require
from synth.emit import package as _package
from synth.emit.backends.c.config import check_precision
from synth.emit.fmu.package import check_fmu_options, fmu_settings
from synth.emit.nodes import check_node_kind, check_ros2_namespace
from synth.emit.package import GenerationResult, RenderedPackage, render, write_package
from synth.emit.period_record import load_sample_period_record
from synth.emit.proof import check_proof_kind
from synth.law.backstepping import derive
from synth.spec.model import Design, PlantSpec, as_design

__all__ = ["GenerationResult", "RenderedPackage", "generate", "render", "write_package"]


# long: the public entry point; its docstring names every option of `synth --plant P`.
def generate(plant: str | Path | PlantSpec | Design, order: int | None = None,
             out: str | Path | None = None, precision: str = "double", force: bool = False,
             *, compile_check: bool = True,
             sample_period_result: str | Path | None = None, node: str | None = None,
             proof: str | None = None, fmu: bool = False, fmi: int | None = None,
             sample_period: float | None = None, ros2: bool = False,
             ros2_namespace: str | None = None) -> GenerationResult:
    """``synth --order N --plant P [--out DIR] [--precision P] [--force]``.

    Loads and validates the spec, derives the law once, renders everything in memory,
    compiles it in a temporary folder, and only then replaces ``out``.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    order : int, optional
        The system order n, when the spec leaves it open.
    out : str or Path, optional
        The output folder (default ``generated/<plant name>`` in the current folder).
    precision : {"double", "float"}
        The C type of every real number.
    force : bool
        Replace synth's own files even when they were edited since synth wrote them.
    compile_check : bool
        Compile the C in the temporary folder before it replaces ``out``.
    sample_period_result : str or Path, optional
        The JSON of ``synth sample-period --json`` for this spec and precision: the measured
        safe sample period is recorded in manifest.json and in the header's comment.
    node : {"dds"}, optional
        Also write a node program per agent that runs its ``step()`` as a process and exchanges
        filter states over Eclipse Cyclone DDS (``make nodes`` builds them).
    proof : {"eva"}, optional
        Also write a Frama-C Eva harness per agent over the spec's ``proof:`` box and a
        ``make prove`` target that counts the alarms (docs/reliability.md).
    fmu, fmi, sample_period : bool, {3, 2} and float, optional
        Also write a co-simulation FMU per agent, ``<P>_<agent>.fmu``, of FMI ``fmi`` (default 3) at
        the fixed step ``sample_period`` (default: ``sample_period_result``'s safe period; with
        neither, each FMU takes its sample period from the master: doStep(h) is one sample of h).
    ros2, ros2_namespace : bool and str, optional
        With ``node="dds"``: the nodes speak as ROS 2 nodes (docs/network.md), in namespace
        ``ros2_namespace`` (default: the plant's name).

    Returns
    -------
    GenerationResult
        The folder, its files and the manifest.

    Raises
    ------
    SpecError, GenerationError, OutputError
        Nothing is written then.
    """
    check_precision(precision)               # every argument before the (slow) derivation
    check_node_kind(node)
    check_proof_kind(proof)
    check_fmu_options(fmi, sample_period, fmu)
    # The output folder is checked under its lock, after the derivation: a check before it,
    # outside the lock, would race with another run writing the same folder.
    design = as_design(plant, order)
    require("node-dds" if node is not None else "generate", design, precision=precision, ros2=ros2)   # what composes
    namespace = check_ros2_namespace(ros2_namespace or design.name) if ros2 else None
    record = (load_sample_period_record(sample_period_result, design, precision)
              if sample_period_result is not None else None)
    fmu_options = fmu_settings(design, precision, fmu, fmi, sample_period, record)
    law = derive(design)
    return _package.generate(law, out=out, precision=precision, force=force, compile_check=compile_check,
                             sample_period=record, node=node, proof=proof, fmu=fmu_options, ros2=namespace)
