"""tugswarm: a decentralised potential-field controller for autonomous tugs around a barge.

The pure core lives in :mod:`tugswarm.core`; :mod:`tugswarm.field` is the public face of the
paper's potential field.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
