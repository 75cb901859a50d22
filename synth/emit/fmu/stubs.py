"""The FMI functions an agent's FMU exports but does not support, with the standard's
signatures (as fmi3FunctionTypes.h and fmi2FunctionTypes.h declare them): the wrapper
templates define each one to refuse (fmiXError; a get or set of no variables is fine), so
that every importer finds every symbol it looks up."""

from __future__ import annotations

import re

# name -> the C parameter list, as the standard's headers write it
_STUBS3: dict[str, str] = {
    "fmi3EnterEventMode": "fmi3Instance instance",
    "fmi3GetFloat32": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                       "nValueReferences, fmi3Float32 values[], size_t nValues"),
    "fmi3GetInt8": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                    "fmi3Int8 values[], size_t nValues"),
    "fmi3GetUInt8": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "fmi3UInt8 values[], size_t nValues"),
    "fmi3GetInt16": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "fmi3Int16 values[], size_t nValues"),
    "fmi3GetUInt16": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "fmi3UInt16 values[], size_t nValues"),
    "fmi3GetUInt32": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "fmi3UInt32 values[], size_t nValues"),
    "fmi3GetInt64": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "fmi3Int64 values[], size_t nValues"),
    "fmi3GetUInt64": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "fmi3UInt64 values[], size_t nValues"),
    "fmi3GetBoolean": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                       "nValueReferences, fmi3Boolean values[], size_t nValues"),
    "fmi3GetString": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "fmi3String values[], size_t nValues"),
    "fmi3GetBinary": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "size_t valueSizes[], fmi3Binary values[], size_t nValues"),
    "fmi3GetClock": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "fmi3Clock values[]"),
    "fmi3SetFloat32": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                       "nValueReferences, const fmi3Float32 values[], size_t nValues"),
    "fmi3SetInt8": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                    "const fmi3Int8 values[], size_t nValues"),
    "fmi3SetUInt8": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "const fmi3UInt8 values[], size_t nValues"),
    "fmi3SetInt16": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "const fmi3Int16 values[], size_t nValues"),
    "fmi3SetUInt16": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "const fmi3UInt16 values[], size_t nValues"),
    "fmi3SetInt32": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "const fmi3Int32 values[], size_t nValues"),
    "fmi3SetUInt32": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "const fmi3UInt32 values[], size_t nValues"),
    "fmi3SetInt64": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "const fmi3Int64 values[], size_t nValues"),
    "fmi3SetUInt64": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "const fmi3UInt64 values[], size_t nValues"),
    "fmi3SetBoolean": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                       "nValueReferences, const fmi3Boolean values[], size_t nValues"),
    "fmi3SetString": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "const fmi3String values[], size_t nValues"),
    "fmi3SetBinary": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                      "const size_t valueSizes[], const fmi3Binary values[], size_t nValues"),
    "fmi3SetClock": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, "
                     "const fmi3Clock values[]"),
    "fmi3GetNumberOfVariableDependencies": ("fmi3Instance instance, fmi3ValueReference valueReference, size_t* "
                                            "nDependencies"),
    "fmi3GetVariableDependencies": ("fmi3Instance instance, fmi3ValueReference dependent, size_t "
                                    "elementIndicesOfDependent[], fmi3ValueReference independents[], size_t "
                                    "elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t "
                                    "nDependencies"),
    "fmi3GetFMUState": "fmi3Instance instance, fmi3FMUState* FMUState",
    "fmi3SetFMUState": "fmi3Instance instance, fmi3FMUState FMUState",
    "fmi3FreeFMUState": "fmi3Instance instance, fmi3FMUState* FMUState",
    "fmi3SerializedFMUStateSize": "fmi3Instance instance, fmi3FMUState FMUState, size_t* size",
    "fmi3SerializeFMUState": ("fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t "
                              "size"),
    "fmi3DeserializeFMUState": ("fmi3Instance instance, const fmi3Byte serializedState[], size_t size, "
                                "fmi3FMUState* FMUState"),
    "fmi3GetDirectionalDerivative": ("fmi3Instance instance, const fmi3ValueReference unknowns[], size_t "
                                     "nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const "
                                     "fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t "
                                     "nSensitivity"),
    "fmi3GetAdjointDerivative": ("fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, "
                                 "const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], "
                                 "size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity"),
    "fmi3EnterConfigurationMode": "fmi3Instance instance",
    "fmi3ExitConfigurationMode": "fmi3Instance instance",
    "fmi3GetIntervalDecimal": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                               "nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]"),
    "fmi3GetIntervalFraction": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                                "nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], "
                                "fmi3IntervalQualifier qualifiers[]"),
    "fmi3GetShiftDecimal": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                            "nValueReferences, fmi3Float64 shifts[]"),
    "fmi3GetShiftFraction": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                             "nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]"),
    "fmi3SetIntervalDecimal": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                               "nValueReferences, const fmi3Float64 intervals[]"),
    "fmi3SetIntervalFraction": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                                "nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]"),
    "fmi3SetShiftDecimal": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                            "nValueReferences, const fmi3Float64 shifts[]"),
    "fmi3SetShiftFraction": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                             "nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]"),
    "fmi3EvaluateDiscreteStates": "fmi3Instance instance",
    "fmi3UpdateDiscreteStates": ("fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* "
                                 "terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, "
                                 "fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, "
                                 "fmi3Float64* nextEventTime"),
    "fmi3EnterContinuousTimeMode": "fmi3Instance instance",
    "fmi3CompletedIntegratorStep": ("fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, "
                                    "fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation"),
    "fmi3SetTime": "fmi3Instance instance, fmi3Float64 time",
    "fmi3SetContinuousStates": ("fmi3Instance instance, const fmi3Float64 continuousStates[], size_t "
                                "nContinuousStates"),
    "fmi3GetContinuousStateDerivatives": ("fmi3Instance instance, fmi3Float64 derivatives[], size_t "
                                          "nContinuousStates"),
    "fmi3GetEventIndicators": "fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators",
    "fmi3GetContinuousStates": "fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates",
    "fmi3GetNominalsOfContinuousStates": "fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates",
    "fmi3GetNumberOfEventIndicators": "fmi3Instance instance, size_t* nEventIndicators",
    "fmi3GetNumberOfContinuousStates": "fmi3Instance instance, size_t* nContinuousStates",
    "fmi3GetOutputDerivatives": ("fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t "
                                 "nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues"),
    "fmi3ActivateModelPartition": ("fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 "
                                   "activationTime"),
}

_STUBS2: dict[str, str] = {
    "fmi2GetBoolean": "fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]",
    "fmi2GetString": "fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]",
    "fmi2SetInteger": "fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]",
    "fmi2SetBoolean": "fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]",
    "fmi2SetString": "fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]",
    "fmi2GetFMUstate": "fmi2Component c, fmi2FMUstate* FMUstate",
    "fmi2SetFMUstate": "fmi2Component c, fmi2FMUstate FMUstate",
    "fmi2FreeFMUstate": "fmi2Component c, fmi2FMUstate* FMUstate",
    "fmi2SerializedFMUstateSize": "fmi2Component c, fmi2FMUstate FMUstate, size_t* size",
    "fmi2SerializeFMUstate": "fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size",
    "fmi2DeSerializeFMUstate": ("fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate* "
                                "FMUstate"),
    "fmi2GetDirectionalDerivative": ("fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown, "
                                     "const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real "
                                     "dvKnown[], fmi2Real dvUnknown[]"),
    "fmi2EnterEventMode": "fmi2Component c",
    "fmi2NewDiscreteStates": "fmi2Component c, fmi2EventInfo* fmi2eventInfo",
    "fmi2EnterContinuousTimeMode": "fmi2Component c",
    "fmi2CompletedIntegratorStep": ("fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint, fmi2Boolean* "
                                    "enterEventMode, fmi2Boolean* terminateSimulation"),
    "fmi2SetTime": "fmi2Component c, fmi2Real time",
    "fmi2SetContinuousStates": "fmi2Component c, const fmi2Real x[], size_t nx",
    "fmi2GetDerivatives": "fmi2Component c, fmi2Real derivatives[], size_t nx",
    "fmi2GetEventIndicators": "fmi2Component c, fmi2Real eventIndicators[], size_t ni",
    "fmi2GetContinuousStates": "fmi2Component c, fmi2Real x[], size_t nx",
    "fmi2GetNominalsOfContinuousStates": "fmi2Component c, fmi2Real x_nominal[], size_t nx",
    "fmi2SetRealInputDerivatives": ("fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer "
                                    "order[], const fmi2Real value[]"),
    "fmi2GetRealOutputDerivatives": ("fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const "
                                     "fmi2Integer order[], fmi2Real value[]"),
    "fmi2CancelStep": "fmi2Component c",
    "fmi2GetStatus": "fmi2Component c, const fmi2StatusKind s, fmi2Status* value",
    "fmi2GetRealStatus": "fmi2Component c, const fmi2StatusKind s, fmi2Real* value",
    "fmi2GetIntegerStatus": "fmi2Component c, const fmi2StatusKind s, fmi2Integer* value",
    "fmi2GetBooleanStatus": "fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value",
    "fmi2GetStringStatus": "fmi2Component c, const fmi2StatusKind s, fmi2String* value",
}


def _parameters(text: str) -> tuple[tuple[str, str], ...]:
    """Each declaration of a parameter list with its name (the last identifier)."""
    out = []
    for decl in text.split(", "):
        m = re.search(r"(\w+)(\[\])?$", decl)
        assert m is not None, decl
        out.append((decl, m.group(1)))
    return tuple(out)


def stubs(version: int) -> tuple[tuple[str, tuple[tuple[str, str], ...]], ...]:
    """(name, ((declaration, parameter name), ...)) of every function FMI ``version`` has and
    the FMU refuses."""
    table = _STUBS3 if version == 3 else _STUBS2
    return tuple((name, _parameters(text)) for name, text in table.items())
