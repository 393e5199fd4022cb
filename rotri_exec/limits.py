"""Physical ranges of the input boundary (`rotri_exec.boundary`), shared with the wire models
(`rotri_exec.service.models`) that document them in the JSON Schemas and the OpenAPI."""

DT_MIN_S = 1e-3  # a dense step faster than 1 kHz is no nominal step of a 250 Hz controller
DT_MAX_S = 10.0
WORKSPACE_BOUND_M = 10.0  # |coordinate| bound of every pose, point and size [m]
JOINT_BOUND_RAD = 12.6  # |q|: two turns either way; the joint limits themselves are checked after
