"""The ``smcjax`` command-line interface (one module per command)."""
