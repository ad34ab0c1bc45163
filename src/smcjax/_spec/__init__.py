"""The documents and names of smcjax, JAX-free: errors, quoting, user code, the registry, the
schema of every document, and file reading and writing. The NumPy bridge and the command line
read documents through this package without importing JAX."""
