"""Inverse kinematics on whole clips: (F, ...) arrays, like the evaluator.

* :func:`two_bone_ik`: analytic two-bone IK (hip-knee-ankle) with a pole;
* :func:`fabrik`: a chain of any length (FABRIK, Aristidou & Lasenby 2011);
* :func:`apply_two_bone`: write a two-bone solution back into local rotations.
"""

from .chain import chain_rotations, fabrik
from .geometry import rotation_between
from .two_bone import apply_two_bone, two_bone_ik

__all__ = ["two_bone_ik", "apply_two_bone", "fabrik", "chain_rotations", "rotation_between"]
