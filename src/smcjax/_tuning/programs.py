"""Programs kept across processes: a jitted function lowered once, saved with ``jax.export``.

JAX's persistent compilation cache (``smcjax._jax_setup``) spares a second process XLA's
compile, not JAX's tracing: a robust tune traces the whole closed loop once per disturbance
kind, for its chunk of iterations and again for the final cost, seconds of Python before XLA
is asked for anything (docs/scaling.md, "Compile once"). :func:`cached_program` keeps the
*lowered* program instead: the first process traces the function, serialises it with
:func:`jax.export.export` into ``exported/`` beside the compilation cache, and a later process
with a function of the same structure deserialises it (milliseconds) and hands it to XLA,
whose compiled program then comes from the persistent cache.

The key
    SHA-256 of the function's name, its static settings, the text of its arguments'
    structure (every module's fields, the arrays as dtype and shape, ``wadler_lindig``'s
    full print, no default hidden) and of the environment: smcjax's version and a digest of
    its source files (a changed checkout never loads an older program), JAX's and jaxlib's
    versions, float64 or not, the device kind and count; every class in the arguments by
    module and name, and a class from outside smcjax, JAX, NumPy and equinox (a plant of the
    user's own file) by the SHA-256 of its source file too. Arguments whose structure has no
    faithful text (a function, an object printed by address, an array too large to print
    whole) are never saved: such a program is traced in every process, as before.

Never trusted
    A file starts with a format line and the SHA-256 of its payload; one that is truncated,
    garbled, of another format or whose program does not take the arguments' shapes is
    ignored and written again from a fresh trace. Writes are atomic (``smcjax._spec.files``);
    a folder that cannot be written only costs the next process its trace.

Same numbers
    The program run is the deserialised one in every process, the first included, so the
    first and the second process compute the same bits; and the exported program is the very
    StableHLO ``jax.jit`` lowers, so they equal the jitted function's
    (``tests/tune/test_programs.py`` compares them).
"""

import dataclasses
import hashlib
import inspect
import os
import re
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import wadler_lindig as wl
from jax.sharding import NamedSharding, PartitionSpec

from .._spec.errors import ConfigError
from .._spec.files import atomic_write
from .._version import __version__

FORMAT = b"smcjax.exported/1\n"
FOLDER = "exported"
# Text that means an argument's printed structure does not determine it: anything printed
# as ``<...>`` (a function, a ufunc, an object by its address), an array NumPy summarised.
_UNFAITHFUL = re.compile(r"<[A-Za-z]| at 0x|\.\.\.")

_programs: dict = {}  # in this process: key -> Program
_source_digest: str | None = None


def program_dir() -> Path | None:
    """``exported/`` in JAX's (local) persistent cache directory; None without one."""
    where = jax.config.jax_compilation_cache_dir
    if not where or "://" in str(where) or os.environ.get("SMCJAX_EXPORT", "1") == "0":
        return None
    return Path(where) / FOLDER


def _sources() -> str:
    """SHA-256 of smcjax's Python sources (name and content), computed once per process."""
    global _source_digest
    if _source_digest is None:
        root = Path(__file__).resolve().parents[1]
        digest = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
        _source_digest = digest.hexdigest()
    return _source_digest


def _jaxlib_version() -> str:
    try:
        from jaxlib import version
    except ImportError:
        return ""
    return str(getattr(version, "__version__", ""))


class _Aval:
    """A leaf in the structure's text: its dtype and shape (``~`` for a weak type)."""

    def __init__(self, leaf):
        self.text = str(jax.typeof(leaf))

    def __repr__(self):
        return self.text


def structure_text(args, filter: bool = False) -> str | None:
    """The arguments' structure as text, or None where the text would not determine it.

    Every leaf is written as its dtype and shape; with ``filter`` (``eqx.filter_jit``'s
    view) only the arrays, the other leaves by their values (constants of the program).
    """
    keep = eqx.is_array if filter else eqx.is_array_like  # another leaf prints itself
    text = wl.pformat(
        jax.tree.map(lambda leaf: _Aval(leaf) if keep(leaf) else leaf, args),
        width=10**9,
        short_arrays=False,
        hide_defaults=False,
    )
    return None if _UNFAITHFUL.search(text) else text


# Packages whose code the key covers by their versions (smcjax's by its sources' digest).
_VERSIONED = ("smcjax", "builtins", "jax", "jaxlib", "numpy", "equinox", "diffrax")


def _types(obj, seen: set, found: set) -> None:
    """Every type in ``obj``: its dataclass fields (a module's static ones included), tuples,
    lists and dicts, recursively."""
    if id(obj) in seen:
        return
    seen.add(id(obj))
    found.add(type(obj))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for field in dataclasses.fields(obj):
            _types(getattr(obj, field.name, None), seen, found)
    elif isinstance(obj, list | tuple):
        for item in obj:
            _types(item, seen, found)
    elif isinstance(obj, dict):
        for key, value in obj.items():
            _types(key, seen, found)
            _types(value, seen, found)


def code_text(args) -> str | None:
    """Every class in ``args`` by module and name, and for a class from outside the versioned
    packages (a plant of the user's own file) the SHA-256 of its source file: the printed
    structure names a class, not its equations. None if such a source cannot be read."""
    found: set = set()
    _types(args, set(), found)
    lines = []
    for kind in sorted(found, key=lambda k: (k.__module__, k.__qualname__)):
        line = f"{kind.__module__}.{kind.__qualname__}"
        if kind.__module__.split(".")[0] not in _VERSIONED:
            try:
                source = inspect.getsourcefile(kind)
                content = Path(source).read_bytes() if source else None
            except (TypeError, OSError):
                content = None
            if content is None:
                return None
            line += " " + hashlib.sha256(content).hexdigest()
        lines.append(line)
    return "\n".join(lines)


def program_key(name: str, args, statics=(), filter: bool = False) -> str | None:
    """The file name (a SHA-256) of ``name``'s program for ``args``; None: never saved."""
    text = structure_text(args, filter)
    code = code_text(args)
    if text is None or code is None:
        return None
    devices = jax.devices()
    parts = [
        FORMAT.decode(),
        name,
        repr(tuple(statics)),
        str(filter),
        text,
        code,
        __version__,
        eqx.__version__,
        _sources(),
        jax.__version__,
        _jaxlib_version(),
        str(jax.config.jax_enable_x64),
        devices[0].platform,
        devices[0].device_kind,
        str(len(devices)),
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _read(path: Path, leaves, devices: int):
    """The exported program saved at ``path``, or None if missing, damaged or not for these
    arguments (their number, shapes and dtypes) and device count."""
    try:
        content = path.read_bytes()
    except OSError:
        return None
    header, _, rest = content.partition(b"\n")
    checksum, _, payload = rest.partition(b"\n")
    if header + b"\n" != FORMAT or checksum != hashlib.sha256(payload).hexdigest().encode():
        return None
    try:
        exported = jax.export.deserialize(bytearray(payload))
    except Exception:  # a payload of another jax, or damage the checksum cannot see
        return None
    avals = [(a.shape, a.dtype) for a in exported.in_avals]
    if avals != [(jax.typeof(x).shape, jax.typeof(x).dtype) for x in leaves]:
        return None
    return exported if exported.nr_devices == devices else None


def _write(path: Path, exported) -> None:
    try:
        payload = bytes(exported.serialize())
    except ImportError:  # jax.export's serialisation needs flatbuffers
        return
    try:
        with atomic_write(path, "wb") as handle:
            handle.write(FORMAT + hashlib.sha256(payload).hexdigest().encode() + b"\n")
            handle.write(payload)
    except (ConfigError, OSError):
        pass  # an unwritable cache only costs the next process its trace


class Program:
    """A compiled program of ``fn(*args)``; call it with arguments of the same structure."""

    def __init__(self, compiled, out_structure, source: str, filter: bool = False):
        self.compiled, self.out_structure, self.filter = compiled, out_structure, filter
        # "traced" (exported by this process), "loaded" (from the file) or "jit" (not saved)
        self.source = source

    def __call__(self, *args):
        leaves = jax.tree.leaves(eqx.filter(args, eqx.is_array) if self.filter else args)
        return jax.tree.unflatten(self.out_structure, self.compiled(*leaves))

    def as_text(self) -> str:
        return self.compiled.as_text()

    def memory_analysis(self):
        return self.compiled.memory_analysis()

    def cost_analysis(self):
        return self.compiled.cost_analysis()


def _replicated(devices: int):
    from .sharding import device_mesh

    return NamedSharding(device_mesh(devices), PartitionSpec())


def cached_program(
    name: str,
    fn: Callable,
    args: tuple,
    *,
    out_structure,
    devices: int = 1,
    statics: tuple = (),
    compiler_options: dict | None = None,
    filter: bool = False,
) -> Program:
    """``fn(*args)`` compiled, from a program saved by an earlier process where there is one.

    Parameters
    ----------
    name : str
        The program's name in the key (one per function).
    fn : callable
        A function of ``args`` (pytrees) returning a pytree of ``out_structure``; its static
        settings already bound, and named in ``statics``.
    args : tuple
        Example arguments: their structure, shapes and dtypes (not values) fix the program.
    out_structure : PyTreeDef
        The structure of ``fn``'s result (known to the caller, so that a loaded program
        needs no trace to rebuild it).
    devices : int
        The devices the program runs on (its arguments and results replicated over them).
    statics : tuple
        ``fn``'s static settings, for the key.
    compiler_options : dict, optional
        XLA's options for the compile (``smcjax._tuning.sharding.compiler_options``).
    filter : bool
        ``eqx.filter_jit``'s view of ``args``: only arrays are arguments of the program, every
        other leaf (a law's exponent, say) is a constant of it. Else ``jax.jit``'s: every
        leaf is an argument.
    """
    dynamic, static = eqx.partition(args, eqx.is_array) if filter else (args, None)
    leaves, in_structure = jax.tree.flatten(dynamic)
    static_leaves, static_structure = jax.tree.flatten(static)
    memo = (
        name,
        in_structure,
        static_structure,
        tuple(static_leaves),
        tuple(str(jax.typeof(x)) for x in leaves),
        tuple(statics),
        devices,
        tuple(sorted((compiler_options or {}).items())),
    )
    try:
        hash(memo)
    except TypeError:  # an unhashable constant: compiled per call, as a plain jit would fail
        memo = None
    if memo is not None and memo in _programs:
        return _programs[memo]

    def flat(*flat_leaves):
        arguments = jax.tree.unflatten(in_structure, flat_leaves)
        out = fn(*(eqx.combine(arguments, static) if filter else arguments))
        found = jax.tree.structure(out)
        if found != out_structure:
            raise TypeError(f"{name} returned {found}, declared {out_structure}")
        return tuple(jax.tree.leaves(out))

    folder = program_dir()
    key = program_key(name, args, statics, filter) if folder is not None else None
    if folder is None or key is None or jax.process_count() > 1:
        compiled = jax.jit(flat).lower(*leaves).compile(compiler_options)
        program = Program(compiled, out_structure, "jit", filter)
    else:
        path = folder / f"{key}.jaxexport"
        exported = _read(path, leaves, devices)
        source = "loaded"
        if exported is None:
            jitted = (
                jax.jit(flat)
                if devices == 1
                else jax.jit(
                    flat, in_shardings=_replicated(devices), out_shardings=_replicated(devices)
                )
            )
            exported = jax.export.export(jitted)(*leaves)
            _write(path, exported)
            source = "traced"
        call = exported.call
        if devices > 1:
            mesh = _replicated(devices).mesh
            call = jax.jit(
                call,
                in_shardings=exported.in_shardings_jax(mesh),
                out_shardings=exported.out_shardings_jax(mesh),
            )
        else:
            call = jax.jit(call)
        compiled = call.lower(*leaves).compile(compiler_options)
        program = Program(compiled, out_structure, source, filter)
    if memo is not None:
        _programs[memo] = program
    return program


def evaluate(cost, vector):
    """``cost(vector)`` as :func:`smcjax._tuning.cost.evaluate_cost` computes it, its program
    kept across processes (:func:`cached_program`)."""
    from .cost import evaluate_cost

    vector = jax.numpy.asarray(vector)
    program = cached_program(
        "evaluate-cost", evaluate_cost, (cost, vector), out_structure=jax.tree.structure(0)
    )
    return program(cost, vector)


def nominal_ise(system, gains: dict, params, x0, config) -> float:
    """The ISE of one traceless rollout, as ``simulate(...).metrics["ise"]`` computes it,
    its program kept across processes."""
    from .._sim.simulate import _jitted_rollout

    gains = {name: jax.numpy.asarray(value, dtype=float) for name, value in gains.items()}
    params = jax.tree.map(lambda v: jax.numpy.asarray(v, dtype=float), params)
    x0 = jax.numpy.asarray(x0, dtype=float)

    def ise(system, gains, params, x0, config):
        return _jitted_rollout(system, gains, params, x0, config, save_trace=False).metrics["ise"]

    args = (system, gains, params, x0, config)
    program = cached_program(
        "nominal-ise", ise, args, out_structure=jax.tree.structure(0), filter=True
    )
    return float(program(*args))
