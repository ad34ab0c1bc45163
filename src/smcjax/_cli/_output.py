"""Helpers shared by the commands: trace CSV, metric tables, JSON."""

import csv
import json
import math
from pathlib import Path

import numpy as np


def to_python(value):
    """JSON-safe Python value: NaN and infinities become None."""
    if isinstance(value, dict):
        return {k: to_python(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_python(v) for v in value]
    arr = np.asarray(value)
    if arr.ndim:
        return [to_python(v) for v in arr.tolist()]
    item = arr.item()
    if isinstance(item, bool):
        return item
    if isinstance(item, float) and not math.isfinite(item):
        return None
    return item


def metrics_dict(metrics: dict) -> dict:
    out = {}
    for name, value in metrics.items():
        v = np.asarray(value).item()
        if name in ("diverged",):
            v = bool(v)
        elif name == "near_singular_steps":
            v = int(v)
        out[name] = v
    return out


def write_trace_csv(path, names, solution) -> None:
    """One row per grid point: t, the plant's state names, u, e, s, then y_d and I."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = [
        np.asarray(solution.ts),
        *np.asarray(solution.states).T,
        np.asarray(solution.u),
        np.asarray(solution.e),
        np.asarray(solution.s),
        np.asarray(solution.reference),
        np.asarray(solution.integral),
    ]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t", *names, "u", "e", "s", "y_d", "I"])
        for row in zip(*columns, strict=True):
            writer.writerow([repr(float(v)) for v in row])


def format_metrics(metrics: dict) -> str:
    lines = []
    width = max(len(k) for k in metrics)
    for name, value in metrics.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
        else:
            text = str(value)
        lines.append(f"{name:<{width}}  {text}")
    return "\n".join(lines)


def dump_json(data, path=None) -> str:
    text = json.dumps(to_python(data), indent=2)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")
    return text
