"""Evaluate single GLSL functions of ``raster/shaders`` on the GPU, one invocation per input row.

The dEQP way of testing shader built-ins, applied to our own functions: a compute shader that
includes ``phong_lighting.glsl`` (exactly as the gl engine's shaders do) reads each row of
arguments from a storage buffer as raw 32-bit words, calls one function, and writes its return
value and ``out``/``inout`` parameters back as raw words (``floatBitsToUint``,
``unpackDouble2x32``), so nothing is rounded on the way in or out: inf, −0 and subnormals
arrive as the bits numpy holds.

The wrapper is generated from the function's own GLSL signature (parsed from the source), so a
conformance row only lists the arguments in GLSL order. Struct arguments (``PointLight``,
``AreaLight``) are read field by field from their declaration. The context is the gl engine's
(``raster.gl_context.get_context``): Mesa llvmpipe here, the GPU's driver on a GPU machine.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from shadecheck.raster.gl import expand_includes, load_shader_sources
from shadecheck.raster.gl_context import get_context

LIGHTING = "phong_lighting.glsl"
INPUT_BINDING, OUTPUT_BINDING = 6, 7  # phong_lighting.glsl uses 0-4
GROUP = 64

# 32-bit words per value, and how a word (or two) becomes the GLSL value / the value a word.
WORDS = {"float": 1, "int": 1, "uint": 1, "bool": 1, "vec2": 2, "vec3": 3, "vec4": 4, "uvec4": 4,
         "double": 2, "dvec2": 4, "dvec3": 6}
BASE = {"float": "float", "int": "int", "uint": "uint", "bool": "bool", "vec2": "float", "vec3": "float",
        "vec4": "float", "uvec4": "uint", "double": "double", "dvec2": "double", "dvec3": "double"}
_READ = {"float": "uintBitsToFloat(in_words[{i}])", "int": "int(in_words[{i}])", "uint": "in_words[{i}]",
         "bool": "(in_words[{i}] != 0u)",
         "double": "packDouble2x32(uvec2(in_words[{i}], in_words[{i} + 1]))"}
_WRITE = {"float": "floatBitsToUint({v})", "int": "uint({v})", "uint": "{v}", "bool": "uint({v})"}


@dataclass(frozen=True)
class Param:
    qualifier: str  # "in", "out" or "inout"
    type: str
    name: str


@dataclass(frozen=True)
class Signature:
    name: str
    returns: str
    params: tuple[Param, ...]

    @property
    def inputs(self) -> tuple[Param, ...]:
        return tuple(p for p in self.params if p.qualifier != "out")

    @property
    def outputs(self) -> tuple[tuple[str, str], ...]:
        """(label, type) of each result: ``return`` first, then out/inout parameters in order."""
        head = (("return", self.returns),) if self.returns != "void" else ()
        return head + tuple((p.name, p.type) for p in self.params if p.qualifier != "in")


FUNCTION = re.compile(r"^(\w+)\s+(\w+)\(([^)]*)\)\s*\{", re.MULTILINE)
STRUCT = re.compile(r"^struct\s+(\w+)\s*\{(.*?)\};", re.MULTILINE | re.DOTALL)


def functions(text: str) -> dict[str, Signature]:
    """Every function defined in a GLSL text, by name (overloads are not used in our shaders)."""
    out = {}
    for returns, name, args in FUNCTION.findall(text):
        params = []
        for arg in filter(None, (a.strip() for a in args.split(","))):
            words = arg.split()
            qualifier = words[0] if words[0] in ("in", "out", "inout") else "in"
            params.append(Param(qualifier, *words[-2:]))
        out[name] = Signature(name, returns, tuple(params))
    return out


def structs(text: str) -> dict[str, list[tuple[str, str]]]:
    """Struct name → [(field type, field name)], comments dropped."""
    out = {}
    for name, body in STRUCT.findall(text):
        body = re.sub(r"//[^\n]*", "", body)
        out[name] = [tuple(f.split()[-2:]) for f in body.split(";") if f.strip()]
    return out


class Layout:
    """How the arguments and results of one function map onto 32-bit words."""

    def __init__(self, signature: Signature, struct_fields: dict[str, list[tuple[str, str]]]):
        self.signature = signature
        self.structs = struct_fields

    def words(self, type_: str) -> int:
        if type_ in self.structs:
            return sum(self.words(t) for t, _ in self.structs[type_])
        return WORDS[type_]

    def read(self, type_: str, offset: int) -> str:
        """A GLSL expression building a value of ``type_`` from words ``offset``… of the row."""
        if type_ in self.structs:
            parts, at = [], offset
            for t, _ in self.structs[type_]:
                parts.append(self.read(t, at))
                at += self.words(t)
            return f"{type_}({', '.join(parts)})"
        base, n = BASE[type_], WORDS[type_] // WORDS[BASE[type_]]
        step = WORDS[base]
        items = [_READ[base].format(i=f"row + {offset + k * step}") for k in range(n)]
        return items[0] if n == 1 else f"{type_}({', '.join(items)})"

    def write(self, type_: str, value: str, offset: int) -> list[str]:
        base, n = BASE[type_], WORDS[type_] // WORDS[BASE[type_]]
        lines = []
        for k in range(n):
            v = value if n == 1 else f"{value}[{k}]"
            if base == "double":
                lines.append(f"{{ uvec2 w = unpackDouble2x32({v}); out_words[out_row + {offset + 2 * k}] = w.x; "
                             f"out_words[out_row + {offset + 2 * k + 1}] = w.y; }}")
            else:
                lines.append(f"out_words[out_row + {offset + k}] = {_WRITE[base].format(v=v)};")
        return lines

    @property
    def in_words(self) -> int:
        return max(1, sum(self.words(p.type) for p in self.signature.inputs))

    @property
    def out_words(self) -> int:
        return sum(self.words(t) for _, t in self.signature.outputs)

    def kernel(self, lighting: str) -> str:
        sig = self.signature
        body, args, at = [], [], 0
        for p in sig.params:
            local = f"a_{p.name}"
            if p.qualifier == "out":
                body.append(f"    {p.type} {local};")
            else:
                body.append(f"    {p.type} {local} = {self.read(p.type, at)};")
                at += self.words(p.type)
            args.append(local)
        call = f"{sig.name}({', '.join(args)})"
        body.append(f"    {sig.returns} r_return = {call};" if sig.returns != "void" else f"    {call};")
        at = 0
        for label, type_ in sig.outputs:
            body += ["    " + line for line in self.write(type_, f"{'r_' if label == 'return' else 'a_'}{label}", at)]
            at += self.words(type_)
        return "\n".join([
            "#version 430", lighting,
            f"layout(local_size_x = {GROUP}) in;",
            f"layout(std430, binding = {INPUT_BINDING}) readonly buffer ConformanceIn {{ uint in_words[]; }};",
            f"layout(std430, binding = {OUTPUT_BINDING}) writeonly buffer ConformanceOut {{ uint out_words[]; }};",
            "uniform uint u_rows;",
            "void main()", "{",
            "    uint index = gl_GlobalInvocationID.x;",
            "    if (index >= u_rows) return;",
            f"    uint row = index * {self.in_words}u;",
            f"    uint out_row = index * {self.out_words}u;",
            *body, "}",
        ])


def encode(layout: Layout, rows: list[tuple]) -> np.ndarray:
    """The rows' arguments (Python values in GLSL order; structs as tuples of fields) as uint32 words."""
    words = np.zeros((len(rows), layout.in_words), np.uint32)

    def put(r: int, at: int, type_: str, value) -> int:
        if type_ in layout.structs:
            for (t, _), v in zip(layout.structs[type_], value, strict=True):
                at = put(r, at, t, v)
            return at
        base, n = BASE[type_], WORDS[type_] // WORDS[BASE[type_]]
        values = np.ravel(np.asarray(value, dtype=object)) if n > 1 else [value]
        assert len(values) == n, (type_, value)
        for v in values:
            if base == "float":
                words[r, at] = np.array([v], np.float32).view(np.uint32)[0]
            elif base == "double":
                words[r, at:at + 2] = np.array([v], np.float64).view(np.uint32)
            elif base == "int":
                words[r, at] = np.array([v], np.int32).view(np.uint32)[0]
            else:
                words[r, at] = np.uint32(int(v))
            at += WORDS[base]
        return at

    for r, row in enumerate(rows):
        at = 0
        for p, value in zip(layout.signature.inputs, row, strict=True):
            at = put(r, at, p.type, value)
    return words


def decode(layout: Layout, words: np.ndarray) -> list[np.ndarray]:
    """Each result (return value, then out params) as an array of its numpy type: (rows, components)."""
    out, at = [], 0
    for _, type_ in layout.signature.outputs:
        n = WORDS[type_]
        chunk = np.ascontiguousarray(words[:, at:at + n])
        base = BASE[type_]
        dtype = {"float": np.float32, "int": np.int32, "uint": np.uint32, "bool": np.uint32,
                 "double": np.float64}[base]
        out.append(chunk.view(dtype).reshape(len(words), -1))
        at += n
    return out


def evaluate(name: str, rows: list[tuple], uniforms: dict | None = None,
             sources: dict[str, str] | None = None) -> list[np.ndarray]:
    """Run GLSL function ``name`` of phong_lighting.glsl on each row: its results, as :func:`decode`.

    Parameters
    ----------
    rows : list of tuples
        The in/inout arguments of each invocation, in GLSL parameter order.
    uniforms : dict, optional
        Values of the file's ``u_*`` uniforms the function reads (e.g. ``u_min_distance``).
    sources : dict, optional
        The shader files (``gl.load_shader_sources``), e.g. with a planted drift.
    """
    sources = sources or load_shader_sources()
    lighting = expand_includes(sources[LIGHTING], sources)
    layout = Layout(functions(lighting)[name], structs(lighting))
    gl = get_context()
    with gl.lock, gl.ctx:  # made current: another engine (the fixed-function one) may have its own context current
        ctx = gl.ctx
        program = ctx.compute_shader(layout.kernel(lighting))
        inputs = ctx.buffer(encode(layout, rows).tobytes())
        outputs = ctx.buffer(reserve=max(4, 4 * layout.out_words * len(rows)))
        try:
            for key, value in {**(uniforms or {}), "u_rows": len(rows)}.items():
                if key in program:  # the driver drops uniforms the function does not read
                    program[key].value = value
            inputs.bind_to_storage_buffer(INPUT_BINDING)
            outputs.bind_to_storage_buffer(OUTPUT_BINDING)
            program.run(group_x=(len(rows) + GROUP - 1) // GROUP)
            words = np.frombuffer(outputs.read(), np.uint32)[: layout.out_words * len(rows)]
        finally:
            for thing in (inputs, outputs, program):
                thing.release()
    return decode(layout, words.reshape(len(rows), layout.out_words))


def ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How many representable floats lie between a and b (float32 or float64); 0 for equal bits,
    for +0 and −0, and for two NaNs; inf where exactly one is NaN."""
    a, b = np.asarray(a), np.asarray(b)
    itype = {4: np.int32, 8: np.int64}[a.dtype.itemsize]
    def ordered(x):
        i = x.view(itype).astype(np.int64)
        # Negative floats: sign-magnitude to a monotone integer line (−0 and +0 meet at 0).
        return np.where(i < 0, -(i & np.iinfo(itype).max), i).astype(np.float64)
    d = np.abs(ordered(a) - ordered(b))
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    return np.where(nan_a & nan_b, 0.0, np.where(nan_a | nan_b, np.inf, d))
