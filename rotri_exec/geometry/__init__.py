"""Collision geometry shared by the checks, the projection and the planner.

The robot's collision primitives and their layouts (:mod:`.sets`), forward kinematics of every
geometry (:mod:`.fk`), the compiled distance kernels and GJK (:mod:`.kernels`, :mod:`.gjk`),
swept-motion bounds (:mod:`.sweep`), the one collision world built on them (:mod:`.world`) and the
one conversion of shapes and placements into coal's (:mod:`.convert`).
"""
