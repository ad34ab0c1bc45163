"""Where names become objects: the registry of plants and controllers.

JAX-free. Each entry holds what the scenario schema needs to validate a document (parameter
names and defaults, state names, relative degree, gain names, which gains must be positive)
and where the class lives; the class, and with it JAX, is imported only when a closed loop is
built. The JAX classes take their class attributes from these entries
(``PlantInfo.class_attributes``), so every fact is written once.

A built-in plant or controller is its module plus one line in :data:`PLANTS` or
:data:`CONTROLLERS`. Users add their own with :func:`register_plant` /
:func:`register_controller`, through the ``smcjax.plants`` / ``smcjax.controllers``
entry-point groups of an installed package, or by naming ``"module:attribute"`` in a
scenario (docs/extending.md).
"""

import dataclasses
import importlib
import importlib.metadata
import importlib.util
import sys
import traceback
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from . import parameters
from .errors import ConfigError

MAX_QUOTED = 80


def cut(text: str) -> str:
    """``text`` cut to :data:`MAX_QUOTED` characters."""
    return text if len(text) <= MAX_QUOTED else f"{text[: MAX_QUOTED - 3]}..."


def cut_lines(text: str, limit: int = 400) -> str:
    """``text`` on one line, at most ``limit`` characters."""
    text = " ".join(text.split())
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def quoted(value: Any) -> str:
    """``repr(value)``, cut to :data:`MAX_QUOTED` characters: error lines quote user input."""
    if isinstance(value, int) and value.bit_length() > 256:
        return f"<an integer of {value.bit_length()} bits>"
    if isinstance(value, list | dict) and len(value) > MAX_QUOTED:
        return f"<a {type(value).__name__} of {len(value)} items>"
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        return f"<a {type(value).__name__}>"
    return cut(text)


@dataclasses.dataclass(frozen=True)
class PlantInfo:
    """What the schema knows of a plant without importing it.

    Attributes
    ----------
    name : str
        The scenario name (``[plant] name``).
    params : type
        The NamedTuple class of its parameters; its defaults are the documented values.
    states : tuple of str
        The display state's components (the CSV columns), in order.
    relative_degree : int
        Relative degree of the controlled output (1 or 2).
    x0 : tuple of float
        The default initial state, in display coordinates.
    input_sign : float
        Sign of G near the operating point.
    rules : mapping
        Parameter -> ``positive``, ``non-negative`` or ``nonzero``.
    options : mapping
        Keys of ``[plant]`` besides name/params/scale, with their defaults (cart_pole's
        ``motor``); passed to the class.
    target : str or object
        ``"module:attribute"`` of the class (built-ins), or the plant class or instance.
    defaults : NamedTuple, optional
        The default parameters when ``params()`` does not give them (a user's plant).
    """

    name: str
    params: type
    states: tuple
    relative_degree: int
    x0: tuple
    input_sign: float = 1.0
    rules: Mapping = dataclasses.field(default_factory=dict)
    options: Mapping = dataclasses.field(default_factory=dict)
    target: Any = None
    defaults: Any = None

    def class_attributes(self) -> tuple:
        """``(name, state_names, relative_degree, input_sign)`` for the plant's class body."""
        return self.name, self.states, self.relative_degree, self.input_sign

    def default_params(self):
        return self.params() if self.defaults is None else self.defaults

    def load(self):
        """The plant class or instance (imports its module)."""
        return _resolve(self.target)

    def build(self, **options):
        """The plant object (imports its module)."""
        target = self.load()
        return target(**options) if isinstance(target, type) else target


@dataclasses.dataclass(frozen=True)
class ControllerInfo:
    """What the schema knows of a controller without importing it.

    Attributes
    ----------
    name : str
    gain_names : tuple of str
        The gains the law needs, in the tuner's order.
    positive_gains : tuple of str
        Gains that must be strictly positive (divisors, or terms the stability proof needs);
        the others must be >= 0.
    relative_degrees : tuple of int
        Plant relative degrees the law is defined for.
    default_gains : mapping
        The thesis's values where it prints them, else smcjax's choice (said in the law's
        docstring).
    gain_intervals : mapping of str to (lo, hi)
        Gains that must lie in the open interval lo < gain < hi (the terminal surface's
        exponent 1 < gamma < 2), checked with ``positive_gains``.
    settings : tuple of str
        The ``[controller]`` settings the class takes besides alpha, switching, boundary.
    target : str or type
    """

    name: str
    gain_names: tuple
    positive_gains: tuple = ()
    relative_degrees: tuple = (2,)
    default_gains: Mapping = dataclasses.field(default_factory=dict)
    gain_intervals: Mapping = dataclasses.field(default_factory=dict)
    settings: tuple = ()
    target: Any = None

    def class_attributes(self) -> tuple:
        """``(name, gain_names, positive_gains, relative_degrees, default_gains,
        gain_intervals)``."""
        return (
            self.name,
            self.gain_names,
            self.positive_gains,
            self.relative_degrees,
            dict(self.default_gains),
            dict(self.gain_intervals),
        )

    def load(self) -> type:
        """The controller class (imports its module)."""
        return _resolve(self.target)

    def build(self, **settings):
        """The controller object with these settings (alpha, switching, boundary, ...)."""
        return self.load()(**settings)


_PI = 3.141592653589793
PLANTS: dict[str, PlantInfo] = {
    info.name: info
    for info in (
        PlantInfo(
            "inverted_pendulum",
            parameters.PendulumParams,
            ("theta", "omega"),
            2,
            (_PI / 60, 0.0),
            -1.0,
            parameters.PARAMETER_RULES["inverted_pendulum"],
            target="smcjax.plants.inverted_pendulum:InvertedPendulum",
        ),
        PlantInfo(
            "cart_pole",
            parameters.CartPoleParams,
            ("x", "v", "theta", "omega"),
            2,
            (0.0, 0.0, _PI / 60, 0.0),
            -1.0,
            parameters.PARAMETER_RULES["cart_pole"],
            MappingProxyType({"motor": False}),
            target="smcjax.plants.cart_pole:CartPole",
        ),
        PlantInfo(
            "van_der_pol",
            parameters.VanDerPolParams,
            ("x1", "x2"),
            2,
            (_PI / 60, 0.0),
            1.0,
            parameters.PARAMETER_RULES["van_der_pol"],
            target="smcjax.plants.van_der_pol:VanDerPol",
        ),
        PlantInfo(
            "conical_tank",
            parameters.ConicalTankParams,
            ("h",),
            1,
            (10.0,),
            1.0,
            parameters.PARAMETER_RULES["conical_tank"],
            target="smcjax.plants.conical_tank:ConicalTank",
        ),
    )
}
"""The built-in plants (one line each)."""

_PID_GAINS = {"Kp": 105.0, "Ki": 4.0, "Kd": 0.8}
# Chapter 4's "Kp = 2, Ki = 125, K1 = 125, K2 = 95, eta = 5" (docs/derivations.md, "The laws").
_CHAPTER4_GAINS = {"Kp": 2.0, "Ki": 125.0, "k1": 125.0, "k2": 95.0, "eps1": 5.0, "eps2": 5.0}
CONTROLLERS: dict[str, ControllerInfo] = {
    info.name: info
    for info in (
        ControllerInfo("none", (), (), (1, 2), target="smcjax.control.none:NoControl"),
        # The thesis prints no PID gains: smcjax's choice for the pendulum (control/pid.py).
        ControllerInfo(
            "pid",
            ("Kp", "Ki", "Kd"),
            (),
            (1, 2),
            {"Kp": 60.0, "Ki": 10.0, "Kd": 6.0},
            target="smcjax.control.pid:PID",
        ),
        ControllerInfo(
            "smc",
            ("lam", "k", "eps"),
            ("lam",),
            default_gains={"lam": 10.0, "k": 35.0, "eps": 1.5},
            target="smcjax.control.smc:SMC",
        ),
        ControllerInfo(
            "pid_smc_eq",
            ("Kp", "Ki", "Kd", "eps"),
            ("Kd",),
            default_gains={**_PID_GAINS, "eps": 1.0},
            target="smcjax.control.pid_smc_eq:PIDSMCEquivalent",
        ),
        ControllerInfo(
            "pid_smc",
            ("Kp", "Ki", "Kd", "k", "ksc"),
            ("Kd",),
            default_gains={**_PID_GAINS, "k": 35.0, "ksc": 1.5},
            target="smcjax.control.pid_smc:PIDSMC",
        ),
        ControllerInfo(
            "pi_smc",
            ("Kp", "Ki", "k", "ksc"),
            ("Kp",),
            (1,),
            {"Kp": 105.0, "Ki": 4.2, "k": 35.0, "ksc": 1.5},
            target="smcjax.control.pi_smc:PISMC",
        ),
        ControllerInfo(
            "pi_2smc",
            ("Kp", "Ki", "k1", "k2", "eps1", "eps2"),
            ("Kp",),
            default_gains=_CHAPTER4_GAINS,
            target="smcjax.control.pi_2smc:PI2SMC",
        ),
        ControllerInfo(
            "pi_2smc_pd",
            ("Kp", "Ki", "k1", "k2", "eps1", "eps2", "c"),
            ("Kp",),
            default_gains={**_CHAPTER4_GAINS, "c": 25.0},
            settings=("blend",),
            target="smcjax.control.pi_2smc_pd:PI2SMCWithPD",
        ),
        # Beyond the thesis (docs/derivations.md, "Beyond the thesis").
        ControllerInfo(
            "super_twisting",
            ("lam", "k1", "k2"),
            ("lam",),
            target="smcjax.control.super_twisting:SuperTwisting",
        ),
        ControllerInfo(
            "terminal",
            ("beta", "gamma", "k", "eps"),
            ("beta",),
            gain_intervals=MappingProxyType({"gamma": (1.0, 2.0)}),
            target="smcjax.control.terminal:Terminal",
        ),
    )
}
"""The built-in controllers (one line each)."""

ENTRY_POINT_GROUPS = {"plant": "smcjax.plants", "controller": "smcjax.controllers"}
_USER: dict[str, dict[str, Any]] = {"plant": {}, "controller": {}}
_TABLES = {"plant": PLANTS, "controller": CONTROLLERS}
_RESOLVED: dict[tuple, Any] = {}


def _resolve(target):
    if not isinstance(target, str):
        return target
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def plant_names() -> tuple[str, ...]:
    """The built-in and registered plant names."""
    return (*PLANTS, *_USER["plant"])


def controller_names() -> tuple[str, ...]:
    return (*CONTROLLERS, *_USER["controller"])


def register_plant(plant) -> PlantInfo:
    """Make ``plant`` (an :class:`smcjax.plants.AbstractPlant` instance or subclass) available
    by its ``name`` in scenarios. Returns its registry entry."""
    info = _plant_info_from(plant, cut(repr(plant)))
    _USER["plant"][info.name] = info
    return info


def register_controller(controller) -> ControllerInfo:
    """Make ``controller`` (an :class:`smcjax.control.AbstractController` subclass) available
    by its ``name`` in scenarios. Returns its registry entry."""
    info = _controller_info_from(controller, cut(repr(controller)))
    _USER["controller"][info.name] = info
    return info


def plant_info(name, *, base: str | Path | None = None) -> PlantInfo:
    """The entry for a plant name, a registered name, an entry point or ``module:attribute``
    (the module looked up in folder ``base`` first, then on ``sys.path``)."""
    return _lookup("plant", name, base)


def controller_info(name, *, base: str | Path | None = None) -> ControllerInfo:
    return _lookup("controller", name, base)


def _lookup(kind: str, name, base):
    if not isinstance(name, str):
        raise ConfigError(f"[{kind}] name must be a string, got {quoted(name)}")
    table = _TABLES[kind]
    if name in table:
        return table[name]
    if name in _USER[kind]:
        return _USER[kind][name]
    if ":" in name:
        # Loaded and checked once per name and folder: the schema asks for the entry often.
        key = (kind, name, None if base is None else str(base))
        if key not in _RESOLVED:
            make = _plant_info_from if kind == "plant" else _controller_info_from
            _RESOLVED[key] = make(load_attribute(name, base), name, name)
        return _RESOLVED[key]
    for entry in importlib.metadata.entry_points(group=ENTRY_POINT_GROUPS[kind], name=name):
        obj = call_user_code(entry.load, name)
        make = _plant_info_from if kind == "plant" else _controller_info_from
        info = make(obj, name, name)
        _USER[kind][name] = info
        return info
    valid = ", ".join(quoted(n)[1:-1] for n in (*table, *_USER[kind]))
    raise ConfigError(f"unknown {kind} {quoted(name)}; valid: {valid} (or 'module:attribute')")


class UserCodeError(ConfigError):
    """An exception raised inside a user's own module; the message carries its traceback,
    cut to the user's frames (the command line prints it and exits 2)."""


def call_user_code(function, where: str, *args):
    try:
        return function(*args)
    except ConfigError:
        raise
    except Exception as err:  # the user's code may raise anything; show them their frames
        frames = [
            frame
            for frame in traceback.extract_tb(err.__traceback__)
            if not frame.filename.startswith(_library_folders())
        ]
        message = cut_lines(f"{where}: {type(err).__name__}: {err}")
        if not frames:  # raised by smcjax or a library on the user's behalf: one line
            raise UserCodeError(message) from None
        lines = "".join(traceback.format_list(frames))
        raise UserCodeError(
            f"{message}\nTraceback of {where} (most recent call last):\n{lines.rstrip()}"
        ) from None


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
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name is not None and module_name.startswith(err.name):
                where = f"beside the scenario ({base}) or " if base is not None else ""
                raise ConfigError(
                    f"{shown}: module {quoted(module_name)} not found {where}on sys.path"
                ) from None
            call_user_code(_raise, spec, err)
        except Exception as err:
            call_user_code(_raise, spec, err)
    if not hasattr(module, attribute):
        raise ConfigError(
            f"{shown}: module {quoted(module_name)} has no attribute {quoted(attribute)}"
        )
    return getattr(module, attribute)


def _raise(err):
    raise err


def _plant_info_from(obj, where: str, name: str | None = None) -> PlantInfo:
    """The entry of a user's plant; ``name`` is its scenario name (default: ``plant.name``)."""
    # A user's plant is a JAX object already: checking its type imports the JAX plant base.
    from ..plants.base import AbstractPlant
    from ..plants.control_affine import check_plant

    if isinstance(obj, type) and issubclass(obj, AbstractPlant):
        plant = call_user_code(obj, where)
    elif isinstance(obj, AbstractPlant):
        plant = obj
    else:
        raise ConfigError(
            f"{quoted(where)} is {quoted(type(obj).__name__)}, not an smcjax.plants.AbstractPlant "
            "instance or subclass"
        )
    params = call_user_code(plant.default_params, where)
    x0 = tuple(float(v) for v in call_user_code(plant.default_x0, where))
    check_plant(plant, params, x0, where)
    return PlantInfo(
        name=plant.name if name is None else name,
        params=type(params),
        states=tuple(plant.state_names),
        relative_degree=int(plant.relative_degree),
        x0=x0,
        input_sign=float(plant.input_sign),
        target=plant,
        defaults=params,
    )


def _controller_info_from(obj, where: str, name: str | None = None) -> ControllerInfo:
    """The entry of a user's controller; ``name`` is its scenario name (default: its own)."""
    from ..control.base import AbstractController

    if not (isinstance(obj, type) and issubclass(obj, AbstractController)):
        raise ConfigError(
            f"{quoted(where)} is {quoted(getattr(obj, '__name__', type(obj).__name__))}, not an "
            "smcjax.control.AbstractController subclass"
        )
    # The scenario passes these settings: a class that cannot take them is refused now.
    call_user_code(lambda: obj(alpha=0.5, switching="sat", boundary=0.05), where)
    return ControllerInfo(
        name=obj.name if name is None else name,
        gain_names=tuple(obj.gain_names),
        positive_gains=tuple(obj.positive_gains),
        relative_degrees=tuple(obj.relative_degrees),
        default_gains=MappingProxyType(dict(obj.default_gains)),
        gain_intervals=MappingProxyType(dict(obj.gain_intervals)),
        target=obj,
    )
