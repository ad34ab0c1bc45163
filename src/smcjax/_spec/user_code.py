"""Calling a user's own code (plants, laws, modules named ``"module:attribute"``) so that
whatever it does becomes one :class:`ConfigError`: its exceptions with the traceback cut to
the user's frames, an attempt to exit the process, and array code that JAX cannot trace.

JAX-free: JAX's tracer errors are recognised by their class names, so the schema and the
NumPy bridge can load user code without importing JAX.
"""

import importlib
import importlib.util
import sys
import traceback
from pathlib import Path

from .errors import ConfigError
from .text import cut_lines, quoted

# JAX's errors for Python control flow or conversions on a traced value (jax.errors).
_TRACER_ERRORS = {
    "ConcretizationTypeError": "uses a traced value where Python needs a concrete one",
    "TracerBoolConversionError": "uses a traced value as a Python bool (an if, and, or, not)",
    "TracerIntegerConversionError": "converts a traced value to a Python int",
    "TracerArrayConversionError": "converts a traced value to a NumPy array",
}
_TRACING_ADVICE = (
    "write it with jax.numpy array operations: jnp.where(condition, a, b) for an if, "
    "jnp.minimum/jnp.maximum/jnp.clip for comparisons, and no float(), int() or np.asarray "
    "of the state or the parameters"
)


class UserCodeError(ConfigError):
    """An exception raised inside a user's own module; the message carries its traceback,
    cut to the user's frames (the command line prints it and exits 2)."""


def call_user_code(function, where: str, *args):
    """``function(*args)``, every failure of the user's code turned into a ConfigError.

    ``where`` names the user's function in the message (``"dc_motor: affine_terms"``).
    """
    try:
        return function(*args)
    except ConfigError:
        raise
    except SystemExit as err:
        raise UserCodeError(
            f"{where}: called sys.exit({quoted(err.code)}); a plant, law or module smcjax "
            "loads must return or raise, not exit the process"
        ) from None
    except Exception as err:  # the user's code may raise anything; show them their frames
        frames = _user_frames(err)
        if _is_tracer_error(err):
            raise UserCodeError(_tracing_message(where, err, frames)) from None
        message = cut_lines(f"{where}: {type(err).__name__}: {err}")
        if not frames:  # raised by smcjax or a library on the user's behalf: one line
            raise UserCodeError(message) from None
        lines = "".join(traceback.format_list(frames))
        raise UserCodeError(
            f"{message}\nTraceback of {where} (most recent call last):\n{lines.rstrip()}"
        ) from None


def untraceable(err: BaseException) -> UserCodeError | None:
    """The one-line error for JAX's tracer error ``err`` raised in a user's own code (a law
    traced inside a rollout, say), or None when ``err`` is not one or no user frame raised it
    (then it is smcjax's bug, and its traceback is kept)."""
    if not _is_tracer_error(err):
        return None
    frames = _user_frames(err)
    if not frames:
        return None
    return UserCodeError(_tracing_message("your code", err, frames))


def _user_frames(err: BaseException) -> list:
    """The frames of ``err``'s traceback in the user's own code (not smcjax's or a library's)."""
    return [
        frame
        for frame in traceback.extract_tb(err.__traceback__)
        if not frame.filename.startswith(_library_folders())
    ]


def _is_tracer_error(err: BaseException) -> bool:
    kind = type(err)
    return kind.__name__ in _TRACER_ERRORS and kind.__module__.startswith("jax")


def _tracing_message(where: str, err: BaseException, frames) -> str:
    """One line: which user function did what, and how to write it so that JAX traces it."""
    what = _TRACER_ERRORS[type(err).__name__]
    if frames:
        frame = frames[-1]
        code = f" `{frame.line.strip()}`" if frame.line else ""
        place = f" in {frame.name} ({Path(frame.filename).name}:{frame.lineno}){code}"
    else:
        place = ""
    return cut_lines(f"{where}: cannot be traced by JAX:{place} {what}; {_TRACING_ADVICE}", 600)


def _library_folders() -> tuple[str, ...]:
    """Folders of smcjax and the libraries it calls user code through: not the user's frames."""
    folders = ["<frozen", str(Path(importlib.__file__).parent)]
    for name in ("smcjax", "equinox", "jax", "jaxlib", "numpy"):
        module = sys.modules.get(name)
        if module is not None and getattr(module, "__file__", None):
            folders.append(str(Path(module.__file__).parent))
    return tuple(folders)


def module_beside(spec: str, base: str | Path | None) -> Path | None:
    """The file ``base/module.py`` of ``"module:attribute"`` if it exists (where
    :func:`load_attribute` looks first), else None."""
    module_name = spec.partition(":")[0]
    if base is None or not module_name:
        return None
    local = Path(base) / f"{module_name.replace('.', '/')}.py"
    try:
        return local if local.is_file() else None
    except (OSError, ValueError):  # an unreadable or malformed folder
        return None


def load_attribute(spec: str, base: str | Path | None = None):
    """The object named by ``"module:attribute"``: the module from ``base/module.py`` if that
    file exists, else imported from ``sys.path``."""
    module_name, _, attribute = spec.partition(":")
    shown = quoted(spec)
    if not module_name or not attribute:
        raise ConfigError(f"{shown} must be 'module:attribute'")
    local = module_beside(spec, base)
    if local is not None:
        key = f"_smcjax_user_{abs(hash(str(local.resolve())))}_{module_name.replace('.', '_')}"
        module = sys.modules.get(key)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(key, local)
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[key] = module
            try:
                call_user_code(loader_spec.loader.exec_module, spec, module)
            except ConfigError:
                del sys.modules[key]
                raise
    else:
        try:
            module = call_user_code(_import_module, spec, module_name)
        except _ModuleMissing:
            where = f"beside the scenario ({base}) or " if base is not None else ""
            raise ConfigError(
                f"{shown}: module {quoted(module_name)} not found {where}on sys.path"
            ) from None
    if not hasattr(module, attribute):
        raise ConfigError(
            f"{shown}: module {quoted(module_name)} has no attribute {quoted(attribute)}"
        )
    return getattr(module, attribute)


class _ModuleMissing(ConfigError):
    """The module itself (not one it imports) is not on sys.path."""


def _import_module(module_name: str):
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name is not None and module_name.startswith(err.name):
            raise _ModuleMissing(module_name) from None
        raise
