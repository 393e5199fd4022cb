# Hard cases the feasibility checker must get right (like TOPPRA's problem suite).
#
# Each case builds a trajectory from `joints` (joint waypoints) or `tcp` (TCP waypoints solved
# by the trajectory IK), with an optional `scene` (rotri-proposal/1 scene), `dt` and `config`
# (CheckConfig overrides), and states what must come out in `expect`:
#   feasible: bool; failed: the exact set of failing non-advisory checks;
#   <check>: {worst: v, tol: t | worst_below: v | worst_above: v, group: g, step: i,
#             substep_positive: true, pair_contains: name, details: {key: [lo, hi]}}
#   events: the grasp schedule's events [[step, arm, event, object], ...]
# Waypoint entries: {q: home | [12 numbers], add: {joint: delta}, set: {joint: value}} or
# {tcp: {left: [x, y, z], right: [x, y, z]}, quat: down | down_x}; `steps: n` interpolates
# n waypoints from the previous entry to this one (default 1: just this one); `gripper: [l, r]`.
# Every expected number is derived from the construction (in the `why`), not from a run.

- name: home_is_free
  why: the scene's home keeps both TCPs 0.3 m above the table, 0.6 m apart
  joints: [{q: home}]
  expect:
    feasible: true
    failed: []
    collision: {worst_above: 0.1}

- name: zero_configuration_is_in_the_table
  why: xarm6.md - with the gripper mounted, q = 0 puts the TCP 6 cm below the base plane
  joints: [{q: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}]
  expect:
    feasible: false
    failed: [collision]
    collision: {group: table, worst_below: -0.05, pair_contains: table}

- name: coincident_wrists
  why: both TCPs at the same pose; coincident wrist capsules of radius 0.045 give -(0.045 + 0.045)
  tcp: [{tcp: {left: [0.4, 0.0, 0.25], right: [0.4, 0.0, 0.25]}, quat: down}]
  expect:
    feasible: false
    failed: [collision]
    collision: {group: inter_arm, worst: -0.09, tol: 1.0e-6}

- name: thin_plate_between_waypoints
  why: left joint 1 turns -0.3 -> 0.3 rad, sweeping the gripper 0.2 m through a 2 mm plate that both waypoints clear
  joints:
    - {q: home, set: {left_joint1: -0.3}}
    - {q: home, set: {left_joint1: 0.3}}
  scene: {objects: [{name: plate, shape: {type: box, size: [0.12, 0.002, 0.06]}, pose: [0.3511, 0.3, 0.2987, 0, 0, 0, 1]}]}
  expect:
    feasible: false
    failed: [collision]
    collision: {group: object, step: 0, substep_positive: true, pair_contains: plate}

- name: thin_plate_waypoints_only_misses_it
  why: the same motion checked at waypoints only (resolution 10 m) does not see the plate - why sweeping matters
  joints:
    - {q: home, set: {left_joint1: -0.3}}
    - {q: home, set: {left_joint1: 0.3}}
  scene: {objects: [{name: plate, shape: {type: box, size: [0.12, 0.002, 0.06]}, pose: [0.3511, 0.3, 0.2987, 0, 0, 0, 1]}]}
  config: {swept_resolution: 10.0}
  expect:
    feasible: true
    failed: []

- name: thin_plate_above_the_path
  why: the plate 0.2 m above the swept gripper (above the wrist too) - no false alarm
  joints:
    - {q: home, set: {left_joint1: -0.3}}
    - {q: home, set: {left_joint1: 0.3}}
  scene: {objects: [{name: plate, shape: {type: box, size: [0.12, 0.002, 0.06]}, pose: [0.3511, 0.3, 0.75, 0, 0, 0, 1]}]}
  expect:
    feasible: true
    failed: []

- name: joint_limit_exceeded_by_1mrad
  why: right joint 1 set 1 mrad beyond its upper limit 2 pi (geometrically the same as home, so only the limit fails)
  joints: [{q: home, set: {right_joint1: 6.284185307179586}}]
  expect:
    failed: [joint_limits]
    joint_limits: {worst: -0.001, tol: 1.0e-12, step: 0}

- name: joint_exactly_at_its_limit
  why: on the boundary is inside (limit_tol 1e-9); left joint 1 at -2 pi is home turned a full circle
  joints: [{q: home, set: {left_joint1: -6.283185307179586}}]
  expect:
    failed: []
    joint_limits: {worst: 0.0, tol: 1.0e-12}

- name: velocity_just_below_the_limit
  why: 0.99 pi * dt per step on left joint 1 (dt 0.1)
  dt: 0.1
  joints:
    - {q: home}
    - {q: home, add: {left_joint1: 0.31101767270538954}}
  expect:
    failed: []
    joint_velocity: {worst: 0.031415926535897934, tol: 1.0e-9}

- name: no_wrap_around_of_continuous_joints
  why: joint 1 from 3.0 to -3.0 rad turns 6 rad (the limits are +-2 pi), not 0.28 rad across pi
  dt: 0.1
  joints:
    - {q: home, set: {right_joint1: 3.0}}
    - {q: home, set: {right_joint1: -3.0}}
  expect:
    failed: [joint_velocity]
    joint_velocity: {worst: -56.858407346410207, tol: 1.0e-9, step: 1}

- name: bar_grasped_on_the_table_and_lifted
  why: both grippers close on a bar resting on the table (resting contact, not a collision) and lift it 0.2 m rigidly
  tcp:
    - {tcp: {left: [0.45, 0.15, 0.12], right: [0.45, -0.15, 0.12]}, quat: down_x, gripper: [1, 1]}
    - {tcp: {left: [0.45, 0.15, 0.02], right: [0.45, -0.15, 0.02]}, quat: down_x, gripper: [1, 1], steps: 4}
    - {tcp: {left: [0.45, 0.15, 0.02], right: [0.45, -0.15, 0.02]}, quat: down_x, gripper: [0, 0], steps: 2}
    - {tcp: {left: [0.45, 0.15, 0.22], right: [0.45, -0.15, 0.22]}, quat: down_x, gripper: [0, 0], steps: 10}
  scene: {objects: [{name: bar, shape: {type: box, size: [0.06, 0.36, 0.04]}, pose: [0.45, 0, 0.02, 0, 0, 0, 1]}]}
  expect:
    feasible: true
    failed: []
    events: [[5, left, grasp, bar], [5, right, grasp, bar]]
    rotri_closure: {details: {max_drift_mm: [0.0, 0.5]}}

- name: bar_pushed_into_the_table
  why: the same grasp, then the bar is pressed 1 cm into the table (beyond the 1 mm contact tolerance)
  tcp:
    - {tcp: {left: [0.45, 0.15, 0.12], right: [0.45, -0.15, 0.12]}, quat: down_x, gripper: [1, 1]}
    - {tcp: {left: [0.45, 0.15, 0.02], right: [0.45, -0.15, 0.02]}, quat: down_x, gripper: [1, 1], steps: 4}
    - {tcp: {left: [0.45, 0.15, 0.02], right: [0.45, -0.15, 0.02]}, quat: down_x, gripper: [0, 0], steps: 2}
    - {tcp: {left: [0.45, 0.15, 0.01], right: [0.45, -0.15, 0.01]}, quat: down_x, gripper: [0, 0], steps: 2}
  scene: {objects: [{name: bar, shape: {type: box, size: [0.06, 0.36, 0.04]}, pose: [0.45, 0, 0.02, 0, 0, 0, 1]}]}
  expect:
    feasible: false
    failed: [collision]
    collision: {group: held_support, worst: -0.01, tol: 2.0e-4, pair_contains: bar}

- name: closure_drift_1mm_passes
  why: the right TCP drifts 1 mm (under the 2 mm tolerance) while both hold the bar
  tcp:
    - {tcp: {left: [0.45, 0.15, 0.02], right: [0.45, -0.15, 0.02]}, quat: down_x, gripper: [0, 0]}
    - {tcp: {left: [0.45, 0.15, 0.12], right: [0.45, -0.149, 0.12]}, quat: down_x, gripper: [0, 0], steps: 6}
  scene:
    objects: [{name: bar, shape: {type: box, size: [0.06, 0.36, 0.04]}, pose: [0.45, 0, 0.02, 0, 0, 0, 1]}]
    held: {left: bar, right: bar}
  expect:
    failed: []
    rotri_closure: {worst: 0.5, tol: 0.06, details: {max_drift_mm: [0.9, 1.1]}}

- name: closure_drift_3mm_fails
  why: "3 mm drift exceeds the 2 mm tolerance, worst = 1 - 3 / 2"
  tcp:
    - {tcp: {left: [0.45, 0.15, 0.02], right: [0.45, -0.15, 0.02]}, quat: down_x, gripper: [0, 0]}
    - {tcp: {left: [0.45, 0.15, 0.12], right: [0.45, -0.147, 0.12]}, quat: down_x, gripper: [0, 0], steps: 6}
  scene:
    objects: [{name: bar, shape: {type: box, size: [0.06, 0.36, 0.04]}, pose: [0.45, 0, 0.02, 0, 0, 0, 1]}]
    held: {left: bar, right: bar}
  expect:
    failed: [rotri_closure]
    rotri_closure: {worst: -0.5, tol: 0.06, step: 6}

- name: handover_left_to_right
  why: left holds a cube, right closes on it (bimanual), left opens (right holds); the cube follows
  tcp:
    - {tcp: {left: [0.4, 0.05, 0.25], right: [0.4, -0.05, 0.25]}, quat: down_x, gripper: [0, 1]}
    - {tcp: {left: [0.4, 0.05, 0.25], right: [0.4, -0.05, 0.25]}, quat: down_x, gripper: [0, 0]}
    - {tcp: {left: [0.4, 0.05, 0.25], right: [0.4, -0.05, 0.25]}, quat: down_x, gripper: [1, 0]}
    - {tcp: {left: [0.4, 0.05, 0.35], right: [0.4, -0.05, 0.25]}, quat: down_x, gripper: [1, 0], steps: 3}
  scene:
    objects: [{name: rod, shape: {type: box, size: [0.03, 0.16, 0.03]}, pose: [0.4, 0.0, 0.25, 0, 0, 0, 1]}]
    held: {left: rod, right: null}
  expect:
    events: [[1, right, grasp, rod], [2, left, release, rod]]

- name: closing_on_nothing
  why: a gripper closing in the air grasps nothing (no event, no error); the cube is 5 cm beside its fingers
  tcp:
    - {tcp: {left: [0.4, 0.3, 0.2], right: [0.4, -0.3, 0.3]}, quat: down_x, gripper: [1, 1]}
    - {tcp: {left: [0.4, 0.3, 0.2], right: [0.4, -0.3, 0.3]}, quat: down_x, gripper: [0, 1]}
  scene: {objects: [{name: cube, shape: {type: box, size: [0.04, 0.04, 0.04]}, pose: [0.4, 0.37, 0.2, 0, 0, 0, 1]}]}
  expect:
    feasible: true
    events: []

- name: descending_onto_a_free_box
  why: the left gripper, open, descends to 2 cm above the table onto a 10 cm tall box (no grasp)
  tcp:
    - {tcp: {left: [0.4, 0.3, 0.3], right: [0.4, -0.3, 0.3]}, quat: down, gripper: [1, 1]}
    - {tcp: {left: [0.4, 0.3, 0.03], right: [0.4, -0.3, 0.3]}, quat: down, gripper: [1, 1], steps: 6}
  scene: {objects: [{name: box, shape: {type: box, size: [0.1, 0.1, 0.1]}, pose: [0.4, 0.3, 0.05, 0, 0, 0, 1]}]}
  expect:
    feasible: false
    failed: [collision]
    collision: {group: object, pair_contains: box}
