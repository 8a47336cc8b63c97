"""Sub-commands of the ``flatfloor`` CLI, one module each (see :mod:`flatfloor.cli`).

A command module defines ``register(subparsers)``. Library code never prints;
these modules are where reporting to the terminal happens.
"""
