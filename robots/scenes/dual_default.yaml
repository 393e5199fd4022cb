# Default dual xArm6 scene: both bases on the near edge of one table, facing +x,
# 0.6 m apart, so that the region around x = 0.35..0.55 m, |y| <= 0.2 m in front of
# them is reachable by both arms with top-down and side grasps.
# Units: metres; poses [x, y, z, qx, qy, qz, qw] in the world frame.
format: rotri-scene/1
robot: dual_xarm6
bases:
  left:  [0.0,  0.30, 0.0, 0.0, 0.0, 0.0, 1.0]
  right: [0.0, -0.30, 0.0, 0.0, 0.0, 0.0, 1.0]
table:
  # top face at z = 0 (the bases stand on it)
  size: [1.0, 1.4, 0.05]
  pose: [0.4, 0.0, -0.025, 0.0, 0.0, 0.0, 1.0]
# Start configuration: both TCPs 0.3 m above the table, pointing down.
home:
  left:  [0.0, -0.45, -0.96, 0.0, 1.41, 0.0]
  right: [0.0, -0.45, -0.96, 0.0, 1.41, 0.0]
objects:
  - name: tray
    shape: {type: box, size: [0.06, 0.36, 0.04]}
    pose: [0.45, 0.0, 0.02, 0.0, 0.0, 0.0, 1.0]
