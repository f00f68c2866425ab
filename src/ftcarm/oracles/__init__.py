"""Independent references the tests and benchmarks check ftcarm against.

Nothing in the core imports this package; it needs the ``test`` extras.
"""
