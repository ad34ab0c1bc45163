"""smcjax's systems in other tools: python-control (docs/python-control.md).

:func:`to_control` and :func:`linearise` are re-exported as ``smcjax.to_control`` and
``smcjax.linearise``. python-control is the optional ``control`` extra, imported only when
they are called.
"""

from .python_control import linearise as linearise
from .python_control import to_control as to_control
