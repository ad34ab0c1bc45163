"""smcjax's plants and closed loops as python-control systems (docs/python-control.md).

:func:`to_control` wraps a plant, or a scenario's closed loop, as a
``control.NonlinearIOSystem`` whose callbacks are smcjax's own JAX functions, jitted once per
system; :func:`linearise` returns a ``control.StateSpace`` of the plant's Jacobians at a point,
computed exactly by forward-mode autodiff (:func:`jax.jacfwd`) instead of by finite
differences. python-control is the optional ``control`` extra (``pip install
'smcjax[control]'``), imported only when one of these functions is called.

Coordinates. A plant integrates its *state* x, which the scenario's x0 and the CSV show in
*display coordinates* (:meth:`~smcjax.plants.AbstractPlant.to_state`,
:meth:`~smcjax.plants.AbstractPlant.to_display`). The two are the same for every plant but the
conical tank, whose state is its volume V [cm^3] and whose display is its level h [cm]. The
systems of :func:`to_control` evolve the state x (the closed loop's z = (x, I)); give their
initial state as ``plant.to_state(x0, params)``. :func:`linearise` linearises in either.
"""

import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._sim.views import loop_functions
from .._spec.errors import ConfigError
from .._spec.schema import choice, number
from .._spec.text import quoted
from .base import COORDINATES, resolve_source, scenario_with_gains, state_names
from .base import vector as as_vector

# The keywords python-control's system constructors take for naming a system and its signals.
NAME_KEYWORDS = ("name", "inputs", "outputs", "states")


def _control(where: str):
    """The ``control`` module, or one line naming the extra that installs it."""
    try:
        import control
    except ImportError:
        raise ConfigError(
            f"{where} needs python-control; install smcjax[control] (pip install "
            "'smcjax[control]')"
        ) from None
    return control


def _naming(keywords: dict, defaults: dict, where: str) -> dict:
    """The system's ``name``, ``inputs``, ``outputs`` and ``states`` keywords: ``defaults``
    (signal name tuples) with the caller's, each of the right length. An unknown keyword is a
    TypeError, as python-control's constructors raise."""
    unknown = sorted(set(keywords) - set(NAME_KEYWORDS))
    if unknown:
        raise TypeError(f"{where}: unrecognized keyword(s): {', '.join(unknown)}")
    out = {key: list(value) for key, value in defaults.items()}
    for key in ("inputs", "outputs", "states"):
        if key not in keywords:
            continue
        value = keywords[key]
        value = [value] if isinstance(value, str) else value
        if not (
            isinstance(value, list | tuple)
            and all(isinstance(v, str) for v in value)
            and len(value) == len(defaults[key])
        ):
            raise ConfigError(
                f"{where}: {key} must be {len(defaults[key])} name(s) (default "
                f"{', '.join(defaults[key])}), got {quoted(value)}"
            )
        out[key] = list(value)
    if "name" in keywords:
        if not isinstance(keywords["name"], str):
            raise ConfigError(f"{where}: name must be a string, got {quoted(keywords['name'])}")
        out["name"] = keywords["name"]
    return out


def _from_control(record):
    """``values -> record``: the plant's parameters from python-control's ``params`` dict.

    python-control passes each system the system's own ``params`` updated with the caller's
    (and an interconnection passes every subsystem all of them), so other keys are ignored;
    the values become floats so that the jitted callbacks are traced once."""
    fields = type(record)._fields

    def convert(values):
        return type(record)(*(float(values[key]) for key in fields))

    return convert


def to_control(source, params=None, *, gains=None, **names):
    """A ``control.NonlinearIOSystem`` of a plant, or of a scenario's closed loop.

    Without ``gains``: the plant, x' = f(t, x, u, d), with inputs ``u`` (the plant's input,
    no actuator limit: the limits belong to the closed loop) and ``d`` (the disturbance, added
    to y^(r) as in (3.4)), output ``y`` (the controlled output) and the plant's state.

    With ``gains`` (``source`` a scenario): the closed loop of the scenario's plant,
    controller, actuator limit and disturbance under those gains, with input ``y_d`` (the
    reference, held as a set-point: its derivatives are taken as 0), outputs ``y`` and ``u``
    (the applied input, after the limits) and state z = (x, I), I the controller's integral
    state (docs/derivations.md), 0 at rest. This is ``smcjax simulate``'s continuous-mode
    loop; a scenario whose ``[reference]`` is a constant y_d gives the same trajectory.

    The callbacks follow python-control's ``f(t, x, u, params)``; ``params`` are the true
    plant's parameters by name (the system's ``params``), so that
    ``control.input_output_response(sys, T, U, X0, params={"mu": 2.0})`` varies them. The
    controller's model follows them, unless the scenario fixes it (``[plant] scale``).

    Parameters
    ----------
    source : Scenario, AbstractPlant or str
        A scenario, a plant (instance or subclass) or a plant name.
    params : NamedTuple or mapping, optional
        The plant's parameters (default: the scenario's true ones, or the plant's defaults);
        a mapping overrides the fields it names.
    gains : GAINS document, path or mapping, optional
        What ``smcjax tune`` writes (the dict or its file), or every gain by name
        (``TuneResult.gains``, ``scenario.controller.gains``).
    **names
        python-control's ``name``, ``inputs``, ``outputs`` and ``states`` (lists of signal
        names of the lengths above); any other keyword is a TypeError.

    Returns
    -------
    control.NonlinearIOSystem
        Continuous-time; its states are the integrated state's components, named by the
        plant's ``state_names`` where those are its coordinates (``x[i]`` otherwise; see the
        module docstring), then ``I``.
    """
    where = "to_control"
    control = _control(where)
    resolved = resolve_source(source, params, where)
    plant, record = resolved.plant, resolved.params
    convert = _from_control(record)
    states = state_names(plant)
    if gains is None:
        defaults = {"inputs": ("u", "d"), "outputs": ("y",), "states": states}
        naming = _naming(names, defaults, where)
        rate = jax.jit(lambda t, x, u, p: plant.dynamics(t, x, u[0], p, u[1]))
        output = jax.jit(lambda t, x, u, p: plant.output(x, p)[None])
    else:
        if resolved.scenario is None:
            raise ConfigError(
                f"{where}: a closed loop needs a scenario (its controller, reference and "
                f"disturbance); got {quoted(type(source).__name__)} with gains"
            )
        loop = loop_functions(scenario_with_gains(resolved.scenario, gains, where))
        defaults = {
            "inputs": ("y_d",),
            "outputs": ("y", "u"),
            "states": (*states, *loop.controller_states),
        }
        naming = _naming(names, defaults, where)
        rate = jax.jit(lambda t, z, y_d, p: loop.rate(t, z, p, y_d[0]))
        output = jax.jit(lambda t, z, y_d, p: jnp.stack(loop.outputs(t, z, p, y_d[0])[:2]))

    # NumPy arguments straight to the jitted functions: jnp.asarray would cost a device_put
    # of its own per call, and solve_ivp calls these thousands of times.
    def update(t, x, u, values):
        return np.asarray(
            rate(float(t), np.asarray(x, float), np.asarray(u, float), convert(values))
        )

    def out(t, x, u, values):
        return np.asarray(
            output(float(t), np.asarray(x, float), np.asarray(u, float), convert(values))
        )

    return control.nlsys(update, out, params=dict(record._asdict()), dt=0, **naming)


def linearise(source, x, u, params=None, *, d=0.0, t=0.0, coordinates="state", **names):
    """The plant's linearisation at (x, u) as a ``control.StateSpace``, from exact Jacobians.

    With f the plant's dynamics and h its output, A = df/dx, B = df/du, C = dh/dx and D = 0 at
    (t, x, u, d), each computed by :func:`jax.jacfwd` (exact to rounding, no step size).
    Input ``u``, output ``y``; at an equilibrium (f = 0) the model is the small-signal one,
    elsewhere the first-order one along the trajectory. Its margins, Bode plots and poles
    follow from python-control (docs/python-control.md).

    Parameters
    ----------
    source : Scenario, AbstractPlant or str
        As :func:`to_control`'s.
    x : array of n floats
        The state to linearise at, in ``coordinates``.
    u : float
        The plant input there.
    params : NamedTuple or mapping, optional
        As :func:`to_control`'s.
    d : float
        The disturbance there (default 0).
    t : float
        The time (the tank's leak opens at ``leak_start``; default 0).
    coordinates : str
        ``state`` (default): x and the model's state are the integrated state, the state of
        :func:`to_control`'s systems. ``display``: the display coordinates xi =
        ``to_display(x)`` (the tank's level h), linearising xi' = (d to_display/dx) f. The
        transfer function from u to y is the same in both.
    **names
        python-control's ``name``, ``inputs``, ``outputs`` and ``states``; any other keyword
        is a TypeError.

    Returns
    -------
    control.StateSpace
    """
    where = "linearise"
    control = _control(where)
    resolved = resolve_source(source, params, where)
    plant, p = resolved.plant, resolved.params
    coordinates = choice(coordinates, COORDINATES, f"{where} coordinates")
    n = len(plant.state_names)
    naming = _naming(
        names,
        {"inputs": ("u",), "outputs": ("y",), "states": state_names(plant, coordinates)},
        where,
    )
    point = jnp.asarray(as_vector(x, n, f"x ({', '.join(plant.state_names)})", where))
    u0 = jnp.asarray(as_vector(u, 1, "u", where)[0])
    d0 = number(d, f"{where}: d")
    t0 = number(t, f"{where}: t")

    def rate(xi, v):
        if coordinates == "state":
            return plant.dynamics(t0, xi, v, p, d0)
        # xi' = (d to_display / dx) x' at x = to_state(xi): the display state's own rate.
        state = plant.to_state(xi, p)
        velocity = plant.dynamics(t0, state, v, p, d0)
        return jax.jvp(lambda s: plant.to_display(s, p), (state,), (velocity,))[1]

    def output(xi):
        state = xi if coordinates == "state" else plant.to_state(xi, p)
        return plant.output(state, p)

    # One compiled program for the three Jacobians: op by op, JAX would compile each of
    # the plant's primitives on its own (the tank's cube root is dozens).
    jacobians = jax.jit(
        lambda xi, v: (*jax.jacfwd(rate, argnums=(0, 1))(xi, v), jax.grad(output)(xi))
    )
    A, B, C = jacobians(point, u0)
    matrices = [np.asarray(A), np.asarray(B)[:, None], np.asarray(C)[None, :], np.zeros((1, 1))]
    if not all(np.all(np.isfinite(m)) for m in matrices):
        raise ConfigError(
            f"{where}: the Jacobians of {plant.name} at x = {point.tolist()}, u = {float(u0)} "
            "are not finite (a point where the model is not differentiable)"
        )
    return control.ss(*matrices, **naming)
