"""Calls every FMI 3.0 function the pmarm units do not support on a live instance (raw ctypes)
and prints, as JSON, each one's status and log lines, and whether the instance was unchanged
and still stepped (run by tests/test_fmi3_units.py in a child: an abort would end it)."""
import ctypes
import json
import sys

from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
# every FMI 3.0 function the units do not support: argument kinds after the instance
# (p pointer, n size_t, u value reference, d double, b boolean)
GETSET = {f"fmi3{d}{t}": "pnpn" for t in ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64")
          for d in ("Get", "Set")}
UNSUPPORTED = {**GETSET, "fmi3GetBinary": "pnppn", "fmi3SetBinary": "pnppn", "fmi3GetClock": "pnp", "fmi3SetClock": "pnp",
    "fmi3GetIntervalDecimal": "pnpp", "fmi3GetIntervalFraction": "pnppp", "fmi3GetShiftDecimal": "pnp",
    "fmi3GetShiftFraction": "pnpp", "fmi3SetIntervalDecimal": "pnp", "fmi3SetIntervalFraction": "pnpp",
    "fmi3SetShiftDecimal": "pnp", "fmi3SetShiftFraction": "pnpp", "fmi3ActivateModelPartition": "ud",
    "fmi3GetNumberOfVariableDependencies": "up", "fmi3GetVariableDependencies": "upppppn",
    "fmi3GetDirectionalDerivative": "pnpnpnpn", "fmi3GetAdjointDerivative": "pnpnpnpn", "fmi3GetOutputDerivatives": "pnppn",
    "fmi3EnterConfigurationMode": "", "fmi3ExitConfigurationMode": "", "fmi3EnterEventMode": "", "fmi3EnterStepMode": "",
    "fmi3EvaluateDiscreteStates": "", "fmi3UpdateDiscreteStates": "pppppp", "fmi3EnterContinuousTimeMode": "",
    "fmi3CompletedIntegratorStep": "bpp", "fmi3SetTime": "d", "fmi3SetContinuousStates": "pn",
    "fmi3GetContinuousStateDerivatives": "pn", "fmi3GetEventIndicators": "pn", "fmi3GetContinuousStates": "pn",
    "fmi3GetNominalsOfContinuousStates": "pn", "fmi3GetNumberOfEventIndicators": "p", "fmi3GetNumberOfContinuousStates": "p"}
KIND = {"p": ctypes.c_void_p, "n": ctypes.c_size_t, "u": ctypes.c_uint32, "d": ctypes.c_double, "b": ctypes.c_bool}
path = sys.argv[1]  # noqa: E305
md = read_model_description(path)
log = []
fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="probe")
fmu.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: log.append(msg.decode()))
fmu.enterInitializationMode(startTime=0.0)
fmu.exitInitializationMode()
outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]
fmu.doStep(0.0, 0.01)
before = fmu.getFloat64(outputs)
result = {}
for name, kinds in UNSUPPORTED.items():
    f = getattr(fmu.dll, name)
    f.argtypes = [ctypes.c_void_p] + [KIND[k] for k in kinds]
    f.restype = ctypes.c_int
    log.clear()
    status = f(fmu.component, *[KIND[k](0) for k in kinds])
    result[name] = [status, list(log)]
for name in ("fmi3InstantiateModelExchange", "fmi3InstantiateScheduledExecution"):
    f = getattr(fmu.dll, name)
    f.restype = ctypes.c_void_p
    log.clear()
    n = 7 if name.endswith("Exchange") else 10
    f.argtypes = [ctypes.c_char_p] * 3 + [ctypes.c_bool] * 2 + [ctypes.c_void_p, type(fmu.logMessage)] + [ctypes.c_void_p] * (n - 7)
    args = [b"me", md.instantiationToken.encode(), None, False, False, None, fmu.logMessage] + [None] * (n - 7)
    result[name] = [f(*args), list(log)]
after = fmu.getFloat64(outputs)
fmu.doStep(0.01, 0.01)
stepped = fmu.getFloat64([len(md.modelVariables) - 1]) == [0.02]  # time: the last value reference
fmu.terminate()
fmu.freeInstance()
print(json.dumps({"calls": result, "unchanged": before == after, "stepped": stepped}))
