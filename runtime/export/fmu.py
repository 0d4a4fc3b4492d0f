"""`axbeam export SCENE --out DIR --fmu`: DIR/<name>.fmu, an FMI 2.0 FMU (model exchange and
co-simulation in one archive) over the exported C of runtime/export/c_program.py.

The archive: modelDescription.xml (every variable with its unit, causality and variability),
sources/ (the exported C and fmu.c, C99 + libm), binaries/<platform>/<id>.so built here with the
system compiler. Co-simulation steps with the export's Radau IIA (re-started at each
communication point, the input held over the step). Inputs: for a force-driven scene the axial
force F_in [N] (its start value is the scene's F(0); it replaces motion.F); a prescribed motion's
l(t) is fixed at export. One instance per process (the C API's work arrays are static).
"""

from __future__ import annotations

import hashlib
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from axbeam.build import CC
from axbeam.errors import BuildError

# (name, BaseUnit exponents) of every unit the variables use
UNITS = {
    "m": {"m": 1},
    "s": {"s": 1},
    "m/s": {"m": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J/s": {"kg": 1, "m": 2, "s": -3},
    "m/s2": {"m": 1, "s": -2},
}
_FMI_UNIT = {"N m": "N.m", "m/s^2": "m/s2"}


def platform() -> str:
    """FMI 2.0's binaries/ folder name for this machine."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("linux"):
        return "linux" + bits
    if sys.platform == "darwin":
        return "darwin" + bits
    raise BuildError(f"`--fmu` builds a binary for Linux or macOS only (this is {sys.platform})")


def fmu_name(scene) -> str:
    """The archive's file name: the scene's name as [A-Za-z0-9_-] (a hostile name is no path)."""
    return (re.sub(r"[^A-Za-z0-9_-]", "_", str(scene.name)) or "scene")[:80] + ".fmu"


def _states(P) -> list[tuple[str, str, str]]:
    """(name, unit, description) of each state entry, in the order of <prefix>scene.h's x."""
    n = P.n
    xi = [(f"xi[{i + 1}]", "m", f"modal coordinate xi_{i + 1}") for i in range(n)]
    xid = [(f"xidot[{i + 1}]", "m/s", f"modal velocity dxi_{i + 1}/dt") for i in range(n)]
    acc = [("W_state", "J", "work of F, int F U dt"), ("D_state", "J", "energy dissipated, int 2 D dt")]
    if P.prescribed:
        return xi + xid + acc
    return [("l_state", "m", "length outside the hub")] + xi + [("U_state", "m/s", "axial speed")] + xid + acc


def model_description(P, ident: str, guid: str, names: list[str]) -> str:
    """modelDescription.xml: outputs (value references 0 .. NY-1), states (NY .. NY+NX-1), their
    derivatives, the force input of a force-driven scene; user text XML-escaped."""
    from axbeam.runtime.outputs.files import COLUMNS, units

    meaning = {name: text for name, _, text in COLUMNS}
    unit = {k: _FMI_UNIT.get(v, v) for k, v in units(names).items()}
    states = _states(P)
    ny, nx = len(names), len(states)
    rows, vr = [], 0

    def var(name, causality, variability, real, description, initial=None):
        nonlocal vr
        init = f" initial={quoteattr(initial)}" if initial else ""
        rows.append(
            f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{vr}\" causality=\"{causality}\" "
            f"variability=\"{variability}\"{init} description={quoteattr(description)}>\n      <Real {real}/>\n"
            "    </ScalarVariable>"
        )
        vr += 1

    for name in names:
        var(name, "output", "continuous", f'unit="{unit[name]}"', meaning.get(name, name))
    x0 = P.initial_state()
    for (name, u, text), v in zip(states, x0):
        var(name, "local", "continuous", f'unit="{u}" start="{float(v)!r}"', text, "exact")
    for k, (name, u, text) in enumerate(states):
        du = {"m": "m/s", "m/s": "m/s2", "J": "J/s"}[u]
        var(f"der({name})", "local", "continuous", f'unit="{du}" derivative="{ny + k + 1}"', f"d/dt of {text}")
    if not P.prescribed:
        F0 = float(P.scene.motion.F(0.0))
        var("F_in", "input", "continuous", f'unit="N" start="{F0!r}"', "axial force on the beam (replaces motion.F)")
    used = sorted({unit[n] for n in names} | {u for _, u, _ in states} | {"m/s2", "J/s", "N"})
    unit_xml = "\n".join(
        f'    <Unit name="{u}"><BaseUnit ' + " ".join(f'{k}="{e}"' for k, e in UNITS[u].items()) + "/></Unit>"
        for u in used
    )
    outputs = "\n".join(f'      <Unknown index="{i + 1}"/>' for i in range(ny))
    ders = "\n".join(f'      <Unknown index="{ny + nx + k + 1}"/>' for k in range(nx))
    t_end = float(P.t_out[-1])
    step = t_end / max(1, len(P.t_out) - 1)
    s = P.scene
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(str(s.name))} guid="{guid}"
  description={quoteattr(str(getattr(s, "description", "") or ""))} generationTool="axbeam export --fmu"
  variableNamingConvention="structured" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="{ident}" canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>
  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false"
    providesDirectionalDerivative="false"/>
  <UnitDefinitions>
{unit_xml}
  </UnitDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="{t_end!r}" tolerance="{float(s.solver.rtol)!r}" stepSize="{step!r}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{outputs}
    </Outputs>
    <Derivatives>
{ders}
    </Derivatives>
    <InitialUnknowns>
{outputs}
{ders}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def fmu_source(P, prefix: str, guid: str, names: list[str]) -> str:
    """fmu.c: the FMI 2.0 functions over <prefix>scene.h and <prefix>solver.h (the FMI types
    declared here as the standard defines them, so no header of the standard is needed)."""
    M = prefix.upper()
    ny, nx = len(names), len(_states(P))
    force = not P.prescribed
    set_force = f"{prefix}scene_set_force(s->F_in_set ? &s->F_in : NULL);" if force else ""
    return f"""/* FMI 2.0 model exchange and co-simulation of the exported scene (axbeam export --fmu; do not
   edit). C99 and libm only. Value references: outputs 0 .. {ny - 1} ({", ".join(names)}), states
   {ny} .. {ny + nx - 1} (<prefix>scene.h's x), their derivatives {ny + nx} .. {ny + 2 * nx - 1}{
        f", the input F_in {ny + 2 * nx}" if force else ""
    }. One instance per process. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include "{prefix}scene.h"
#include "{prefix}solver.h"

#define NX {M}NX
#define NY {M}NY
#define FMI2_EXPORT __attribute__((visibility("default")))
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum {{ fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending }} fmi2Status;
typedef enum {{ fmi2ModelExchange, fmi2CoSimulation }} fmi2Type;
typedef enum {{ fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated }} fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {{
  fmi2CallbackLogger logger;
  void *(*allocateMemory)(size_t, size_t);
  void (*freeMemory)(void *);
  void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
  fmi2ComponentEnvironment componentEnvironment;
}} fmi2CallbackFunctions;
typedef struct {{
  fmi2Boolean newDiscreteStatesNeeded, terminateSimulation, nominalsOfContinuousStatesChanged,
      valuesOfContinuousStatesChanged, nextEventTimeDefined;
  fmi2Real nextEventTime;
}} fmi2EventInfo;

typedef struct {{
  double t, x[NX], F_in, rtol;
  int F_in_set;
  fmi2CallbackFunctions cb;
  char name[64];
}} inst_t;

static int in_use = 0;
static {prefix}radau R;

static fmi2Status fail(inst_t *c, const char *what) {{
  if (c != NULL && c->cb.logger != NULL)
    c->cb.logger(c->cb.componentEnvironment, c->name, fmi2Error, "logStatusError", "%s", what);
  return fmi2Error;
}}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) {{ return "default"; }}
FMI2_EXPORT const char *fmi2GetVersion(void) {{ return "2.0"; }}
FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {{
  (void)c; (void)on; (void)n; (void)cat;
  return fmi2OK;
}}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type type, fmi2String guid,
                                          fmi2String resources, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {{
  (void)type; (void)resources; (void)visible; (void)loggingOn;
  if (functions == NULL || functions->allocateMemory == NULL || guid == NULL || strcmp(guid, "{
        guid
    }") != 0) return NULL;
  if (in_use || {prefix}scene_init()) {{
    if (functions->logger != NULL)
      functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                        in_use ? "one instance per process" : "out of memory");
    return NULL;
  }}
  inst_t *c = functions->allocateMemory(1, sizeof(inst_t));
  if (c == NULL) return NULL;
  memset(c, 0, sizeof *c);
  c->cb = *functions;
  if (instanceName != NULL) strncpy(c->name, instanceName, sizeof c->name - 1);
  memcpy(c->x, {prefix}scene_x0, sizeof c->x);
  c->rtol = {prefix}scene_rtol;
  in_use = 1;
  return c;
}}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) {{
  if (c == NULL) return;
  inst_t *s = c;
  if (s->cb.freeMemory != NULL) s->cb.freeMemory(s);
  in_use = 0;
}}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real t0,
                                           fmi2Boolean stopDefined, fmi2Real stop) {{
  inst_t *s = c;
  (void)stopDefined; (void)stop;
  if (s == NULL) return fmi2Error;
  if (tolDefined && !(tol >= 1e-14 && tol <= 1.0)) return fail(s, "tolerance must be in [1e-14, 1]");
  if (tolDefined) s->rtol = tol;
  if (!isfinite(t0)) return fail(s, "startTime must be finite");
  s->t = t0;
  return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {{ return c ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {{ return c ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) {{ return c ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) {{
  inst_t *s = c;
  if (s == NULL) return fmi2Error;
  memcpy(s->x, {prefix}scene_x0, sizeof s->x);
  s->t = 0.0;
  s->F_in_set = 0;
  s->rtol = {prefix}scene_rtol;
  return fmi2OK;
}}

static int evaluate(inst_t *s, double *y, double *dx) {{
  {set_force}
  if (y != NULL && {prefix}scene_outputs(s->t, s->x, y)) return 1;
  if (dx != NULL && {prefix}scene_rhs(s->t, s->x, dx)) return 1;
  return 0;
}}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {{
  inst_t *s = c;
  double y[NY], dx[NX];
  int need_y = 0, need_dx = 0;
  if (s == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
  for (size_t i = 0; i < nvr; ++i) {{
    if (vr[i] < NY) need_y = 1;
    else if (vr[i] >= NY + NX && vr[i] < NY + 2 * NX) need_dx = 1;
  }}
  if ((need_y || need_dx) && evaluate(s, need_y ? y : NULL, need_dx ? dx : NULL))
    return fail(s, "evaluation failed (l outside the coefficient table, or a generated function failed)");
  for (size_t i = 0; i < nvr; ++i) {{
    const fmi2ValueReference r = vr[i];
    if (r < NY) value[i] = y[r];
    else if (r < NY + NX) value[i] = s->x[r - NY];
    else if (r < NY + 2 * NX) value[i] = dx[r - NY - NX];
{
        "    else if (r == NY + 2 * NX) value[i] = s->F_in_set ? s->F_in : " + repr(float(P.scene.motion.F(0.0))) + ";"
        if force
        else ""
    }
    else return fail(s, "unknown value reference");
  }}
  return fmi2OK;
}}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[]) {{
  inst_t *s = c;
  if (s == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
  for (size_t i = 0; i < nvr; ++i) {{
    const fmi2ValueReference r = vr[i];
    if (!isfinite(value[i])) return fail(s, "a value is not finite");
    if (r >= NY && r < NY + NX) s->x[r - NY] = value[i];
{"    else if (r == NY + 2 * NX) { s->F_in = value[i]; s->F_in_set = 1; }" if force else ""}
    else return fail(s, "only states{" and the input F_in" if force else ""} can be set");
  }}
  return fmi2OK;
}}

#define NO_VALUES(T, fn, Q) \\
  FMI2_EXPORT fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, Q T v[]) \\
  {{ (void)vr; (void)v; return c != NULL && nvr == 0 ? fmi2OK : fmi2Error; }}
NO_VALUES(fmi2Integer, fmi2GetInteger, )
NO_VALUES(fmi2Boolean, fmi2GetBoolean, )
NO_VALUES(fmi2String, fmi2GetString, )
NO_VALUES(fmi2Integer, fmi2SetInteger, const)
NO_VALUES(fmi2Boolean, fmi2SetBoolean, const)
NO_VALUES(fmi2String, fmi2SetString, const)

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) {{
  (void)st; return fail(c, "no FMU state");
}}
FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {{ (void)st; return fail(c, "no FMU state"); }}
FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) {{
  (void)st; return fail(c, "no FMU state");
}}
FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {{
  (void)st; (void)n; return fail(c, "no FMU state");
}}
FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {{
  (void)st; (void)b; (void)n; return fail(c, "no FMU state");
}}
FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st) {{
  (void)st; (void)b; (void)n; return fail(c, "no FMU state");
}}
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                                    fmi2Real dz[]) {{
  (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
  return fail(c, "no directional derivatives");
}}

/* model exchange */
FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) {{ return c ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {{
  if (c == NULL || e == NULL) return fmi2Error;
  memset(e, 0, sizeof *e);
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {{ return c ? fmi2OK : fmi2Error; }}
FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enter,
                                                   fmi2Boolean *terminate) {{
  (void)noSetPrior;
  if (c == NULL || enter == NULL || terminate == NULL) return fmi2Error;
  *enter = 0;
  *terminate = 0;
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {{
  inst_t *s = c;
  if (s == NULL || !isfinite(t)) return fmi2Error;
  s->t = t;
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {{
  inst_t *s = c;
  if (s == NULL || x == NULL || nx != NX) return fmi2Error;
  memcpy(s->x, x, sizeof s->x);
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {{
  inst_t *s = c;
  if (s == NULL || dx == NULL || nx != NX) return fmi2Error;
  if (evaluate(s, NULL, dx)) return fail(s, "the right-hand side failed (l outside the coefficient table?)");
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t ni) {{
  (void)z;
  return c != NULL && ni == 0 ? fmi2OK : fmi2Error;
}}
FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {{
  inst_t *s = c;
  if (s == NULL || x == NULL || nx != NX) return fmi2Error;
  memcpy(x, s->x, sizeof s->x);
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {{
  if (c == NULL || x == NULL || nx != NX) return fmi2Error;
  for (size_t i = 0; i < nx; ++i) x[i] = 1.0;
  return fmi2OK;
}}

/* co-simulation: Radau IIA over each communication step, the input held */
FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[], const fmi2Real value[]) {{
  (void)vr; (void)nvr; (void)order; (void)value;
  return fail(c, "no input derivatives");
}}
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[]) {{
  (void)vr; (void)nvr; (void)order; (void)value;
  return fail(c, "no output derivatives");
}}
FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {{
  inst_t *s = c;
  (void)noSetPrior;
  if (s == NULL || !(h > 0.0) || !isfinite(t)) return fmi2Error;
  {set_force}
  double x[NX];
  memcpy(x, s->x, sizeof x);
  int status = {prefix}radau_init(&R, t, x, t + h, s->rtol, {prefix}scene_atol * s->rtol / {prefix}scene_rtol,
                                  {prefix}scene_max_steps);
  if (!status) status = {prefix}radau_to(&R, t + h, x);
  if (status) {{
    char msg[160];
    snprintf(msg, sizeof msg, "Radau IIA failed at t = %.17g s (code %d)", R.st.t_fail, status);
    return fail(s, msg);
  }}
  memcpy(s->x, x, sizeof x);
  s->t = t + h;
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {{ return fail(c, "no asynchronous steps"); }}
FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {{
  (void)k; (void)v; return fail(c, "no status");
}}
FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {{
  inst_t *s = c;
  if (s == NULL || v == NULL || k != fmi2LastSuccessfulTime) return fmi2Discard;
  *v = s->t;
  return fmi2OK;
}}
FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {{
  (void)k; (void)v; return c ? fmi2Discard : fmi2Error;
}}
FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {{
  (void)k; (void)v; return c ? fmi2Discard : fmi2Error;
}}
FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {{
  (void)k; (void)v; return c ? fmi2Discard : fmi2Error;
}}
"""


def write_fmu(P, out: Path) -> Path:
    """Build out/<name>.fmu from the exported C in `out` (the export's staging folder)."""
    from axbeam.runtime.export.c_program import output_names, scene_prefix

    prefix = scene_prefix(out)
    ident = prefix.rstrip("_") + "_fmu"
    names = output_names(P.scene)
    sources = sorted(p for p in out.iterdir() if p.suffix in (".c", ".h") and p.name != "simulate.c")
    digest = hashlib.sha256(b"".join(p.name.encode() + p.read_bytes() for p in sources)).hexdigest()
    guid = "{" + "-".join((digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])) + "}"
    (out / "fmu.c").write_text(fmu_source(P, prefix, guid, names))
    xml = model_description(P, ident, guid, names)
    sources = sorted(p for p in out.iterdir() if p.suffix in (".c", ".h") and p.name != "simulate.c")
    build = out / "fmu-build"
    build.mkdir()
    lib = build / f"{ident}.so"
    cmd = [CC, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-I", str(out)]
    cmd += [str(p) for p in sources if p.suffix == ".c"] + ["-o", str(lib), "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise BuildError(f"building the FMU's binary failed: {' '.join(cmd)}\n{run.stderr[-2000:]}")
    path = out / fmu_name(P.scene)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(lib, f"binaries/{platform()}/{ident}.so")
        for p in sources:
            z.write(p, f"sources/{p.name}")
    lib.unlink()
    build.rmdir()
    return path


__all__ = ["write_fmu", "model_description", "fmu_source", "fmu_name", "platform", "escape"]
