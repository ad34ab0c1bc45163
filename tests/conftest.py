"""Test-session settings.

smcjax's persistent compilation cache (``SMCJAX_CACHE_DIR``) in a temporary folder, never the
user's own, shared with the CLI subprocesses through the environment: the same closed-loop
programs are compiled by many tests and commands, and compiling them once keeps the suite
within its time budget. It must be set before smcjax is imported; a cache folder given to JAX
itself would take precedence, so it is removed from the environment.
"""

import os
import tempfile

os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
os.environ["SMCJAX_CACHE_DIR"] = tempfile.mkdtemp(prefix="smcjax-xla-")
