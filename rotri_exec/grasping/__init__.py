"""The one model of holds: what each hand holds, and what rides on it, step by step.

Pinch grasps (an object between the pads of a closing gripper), what rides on or is attached to a
held object, and the geometry of the fingers (:mod:`.fingers`). Every part that needs to know what
is held asks this package.
"""
