"""Retargeting: play one rig's animation on another rig with the same structure.

:func:`retarget.retarget` computes the new clips; :mod:`.match` matches
joints by name; :mod:`.footlock` plants feet through contacts with IK.
"""
