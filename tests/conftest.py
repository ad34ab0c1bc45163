"""Test-session settings.

A persistent XLA compilation cache in a temporary folder, shared with the CLI subprocesses
through the environment: the same closed-loop programs are compiled by many tests and
commands, and compiling them once keeps the suite within its time budget. It must be set
before JAX is imported.
"""

import os
import tempfile

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="smcjax-xla-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
