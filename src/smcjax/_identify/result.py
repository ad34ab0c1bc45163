"""What :func:`smcjax.identify` returns: :class:`IdentifyResult`, the fitted scenario
document (:func:`fitted_document`) and its figure (:func:`plot_identification`)."""

import dataclasses
from pathlib import Path

import numpy as np

from .._spec.files import write_text
from .._spec.schema import parse_toml, read_text
from .log import ExperimentLog
from .quality import FitQuality


@dataclasses.dataclass
class IdentifyResult:
    """What :func:`identify` found.

    Attributes
    ----------
    scenario : Scenario
        The input scenario.
    fitted_scenario : Scenario
        The input scenario with the fitted values in ``[plant] params`` (and no ``scale`` on
        them): ready for :func:`smcjax.tune`.
    params, start : dict
        Fitted and start values of the fitted parameters; with ``fit_x0``, also the fitted
        initial states, as ``"x0.<state>"``. One held on a bound is the bound; an
        insensitive one (``insensitive``) keeps its start.
    stderr : dict
        Standard error of each, ``"undetermined"`` or ``"at bound"``.
    correlation : dict of dict
        Correlation of each pair (None where one has no standard error).
    undetermined, at_bound : tuple of str
        Parameters the data do not determine (``smcjax._identify.covariance``); parameters
        held on a bound of their box, where the optimum lies (their value is the bound).
    insensitive : dict
        ``name -> rise`` of the undetermined parameters that the output hardly depends on
        (held at their start): the least rise of the sum of squared residuals, in units of
        the residual variance, when the parameter is held a factor 2 up or down (below 1).
    initial_state : dict
        The replay's fitted initial state (display coordinates), every component.
    rmse : float
        Root-mean-square output error of the fitted replay over all samples.
    iterations : int
        Levenberg-Marquardt steps.
    log : ExperimentLog
    predicted : (N,) array
        The fitted replay's output at every sample.
    bounds : dict
        The ``(lo, hi)`` box of each fitted parameter.
    quality : FitQuality
        The residuals against the noise, their whiteness and the parameters on a bound, with
        the thresholds (``smcjax._identify.quality``); ``quality.poor`` and
        ``quality.warning()``.
    timing : dict
        ``compile_s`` (0 where an earlier call in this process compiled the same structure)
        and ``run_s`` of the fit.
    """

    scenario: object
    fitted_scenario: object
    params: dict
    start: dict
    stderr: dict
    correlation: dict
    undetermined: tuple
    at_bound: tuple
    initial_state: dict
    rmse: float
    iterations: int
    log: ExperimentLog
    predicted: np.ndarray
    bounds: dict
    insensitive: dict
    quality: FitQuality
    timing: dict

    def to_json(self) -> dict:
        """``{"params", "stderr", "correlation", "rmse", "iterations", "quality"}``."""
        return {
            "params": dict(self.params),
            "stderr": dict(self.stderr),
            "correlation": {k: dict(v) for k, v in self.correlation.items()},
            "rmse": self.rmse,
            "iterations": self.iterations,
            "quality": self.quality.to_json(),
        }

    @property
    def plant_params(self) -> dict:
        """The fitted plant parameters (without fitted initial states)."""
        return {k: v for k, v in self.params.items() if not k.startswith("x0.")}

    def fitted_document(self, document: dict | None = None) -> dict:
        """The scenario document (a parsed TOML; default: the input scenario's source file)
        with the fitted values in ``[plant] params`` and no ``scale`` factor on them."""
        if document is None:
            document = _source_document(self.scenario)
        return fitted_document(document, self.plant_params)

    def write_toml(self, path, document: dict | None = None) -> Path:
        """Write the fitted scenario as TOML, atomically (a temporary file, then a rename).

        What is written must load: it is validated first as the input scenario was, a
        ``"module:attribute"`` plant or controller looked up beside the input scenario's file
        (where it was found), then on ``sys.path``.
        """
        import tomli_w

        from .._spec.schema import scenario_from_dict

        data = self.fitted_document(document)
        scenario_from_dict(data, source=self.scenario.source)
        return write_text(path, tomli_w.dumps(data))


def _drop_none(value):
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def _source_document(scenario) -> dict:
    if scenario.source and Path(scenario.source).is_file():
        return parse_toml(read_text(scenario.source, "scenario"), scenario.source)
    return _drop_none(scenario.to_dict())


def fitted_document(document: dict, values: dict) -> dict:
    """A copy of a scenario document with ``values`` in ``[plant] params``, unscaled."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in document.items()}
    plant = data.setdefault("plant", {})
    plant["params"] = {**plant.get("params", {}), **{k: float(v) for k, v in values.items()}}
    scale = {k: v for k, v in plant.get("scale", {}).items() if k not in values}
    if scale:
        plant["scale"] = scale
    else:
        plant.pop("scale", None)
    return data


def plot_identification(result: IdentifyResult, path=None, *, title=None):
    """Measured and fitted output, the residual and the input over time; PNG at ``path``."""
    from ..plot import _save, plt

    log = result.log
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(log.t, log.y, ".", ms=2, color="0.5", label=f"measured ({log.columns[2]})")
    axes[0].plot(log.t, result.predicted, lw=1.2, label="fitted replay")
    axes[0].set_ylabel("output")
    axes[1].plot(log.t, log.y - result.predicted, lw=0.8)
    axes[1].set_ylabel("measured - fitted")
    axes[2].step(log.t, log.u, where="post", lw=0.8)
    axes[2].set_ylabel(f"input ({log.columns[1]})")
    axes[2].set_xlabel(f"time [s] ({log.columns[0]})")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    text = ", ".join(
        f"{n} = {v:.5g}" + (f" ({err})" if isinstance(err, str) else f" +- {err:.2g}")
        for n, v in result.params.items()
        for err in [result.stderr[n]]
    )
    poor = "; poor fit" if result.quality.poor else ""
    fig.suptitle(
        f"{title + ': ' if title else ''}{text}; RMSE {result.rmse:.3g}{poor}", fontsize=9
    )
    fig.tight_layout()
    return _save(fig, path)
