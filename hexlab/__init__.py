"""hexlab: the multibody gait lab of a six-legged robot.

The engine (this package) is pure Python on numpy, pinocchio, qpsolvers and trimesh; it never
imports the web layer in ``server/``.
"""

__version__ = "0.1.0"
