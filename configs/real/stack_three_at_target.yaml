# Real-robot perception config for StackThreeAtTarget (paper Sec. IV-E).
#   league-ms real StackThreeAtTarget --config configs/real/stack_three_at_target.yaml ...
# Loaded and validated by league_ms.perception.load_perception_config (unknown keys are errors;
# layout documented in configs/real/example_stack_three.yaml). Units: metres and degrees.
#
# Frames: "base" is the Panda's base (panda_link0), z up, the table top at z = 0. Each object's
# frame is the frame of the simulator entity of the same name (league_ms.real.bindings):
#   cube1..cube3  the centre of a 4 cm cube (ManiSkill actor);
#   target        the centre of the target region on the table (StackAtTarget's target_pos).
# The tag frame: origin at the centre of the black square, x right and y up on the upright
# printed tag, z out of the printed face; size = edge of the black square (printed with its
# white ring: size * 10 / 8). Tags printed from the official apriltag-imgs tag36h11 set.

task: StackThreeAtTarget

camera:
  name: scene_cam
  # A RealSense D435 colour stream at 1920x1080 (factory intrinsics are close to these; use your
  # camera's, e.g. from RealSenseSource.camera_model() or cv2.calibrateCamera). At 1280x720 the
  # side tags of the bottom cube of a stack are often too small to pass the detector's gates.
  width: 1920
  height: 1080
  K: [[1365.0, 0.0, 959.5],
      [0.0, 1365.0, 539.5],
      [0.0, 0.0, 1.0]]
  # Across the table from the robot, 0.5 m up, looking back at the workspace 43 deg down. On a
  # real setup, replace it with your calibration (league_ms.perception.calibrate_extrinsic ->
  # ExtrinsicCalibration.as_config_pose()).
  T_base_cam:
    p: [1.065, 0.0, 0.50]
    rpy_deg: [-137.0, 0.0, 90.0]

detector:
  family: tag36h11
  tag_source: official
  quad_decimate: 1.0          # 2.4 cm side tags are 35-55 px at 0.6-0.9 m; decimation misses some
  quad_sigma: 0.0
  refine_edges: true
  decode_sharpening: 0.25
  threads: 1
  max_hamming: 0
  min_decision_margin: 20.0
  min_side_px: 10.0
  max_reprojection_error_px: 1.0
  min_ambiguity_ratio: 3.0
  ambiguity_rotation_deg: 5.0
  refine_corners: true
  max_blur_cells: 0.6         # tightened from 0.7: under 9 px of motion blur one 2.4 cm side tag
                              # passed at 0.65 with an 18 mm pose error (30 rendered scenes x 5
                              # blur levels; every other tag within 1.5 mm; sharp renders <= 0.62)
  min_edge_contrast: 25.0
  corner_offset_px: -0.5

# 4 cm cubes: a 3 cm tag on the top and a 2.4 cm one on each side face (whichever faces the
# camera after a random yaw). The side tags sit 4 mm below the face centre: in a stack, the cube
# above (turned by another yaw) overhangs the top of the faces below it, and at 45 deg of relative
# yaw hid the upper rows of centred 3 cm tags from this camera (the bottom cube of 12 rendered
# towers was lost 6 times with those, once with these).
objects:
  cube1:
    tags:
      - {id: 0, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0202]}}
      - {id: 1, size: 0.024, T_obj_tag: {p: [0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 2, size: 0.024, T_obj_tag: {p: [0.0, 0.0202, -0.004], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 3, size: 0.024, T_obj_tag: {p: [-0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 4, size: 0.024, T_obj_tag: {p: [0.0, -0.0202, -0.004], rpy_deg: [90.0, 0.0, 0.0]}}
  cube2:
    tags:
      - {id: 5, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0202]}}
      - {id: 6, size: 0.024, T_obj_tag: {p: [0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 7, size: 0.024, T_obj_tag: {p: [0.0, 0.0202, -0.004], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 8, size: 0.024, T_obj_tag: {p: [-0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 9, size: 0.024, T_obj_tag: {p: [0.0, -0.0202, -0.004], rpy_deg: [90.0, 0.0, 0.0]}}
  cube3:
    tags:
      - {id: 10, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0202]}}
      - {id: 11, size: 0.024, T_obj_tag: {p: [0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 12, size: 0.024, T_obj_tag: {p: [0.0, 0.0202, -0.004], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 13, size: 0.024, T_obj_tag: {p: [-0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 14, size: 0.024, T_obj_tag: {p: [0.0, -0.0202, -0.004], rpy_deg: [90.0, 0.0, 0.0]}}
  # The target region (6 cm square) is printed on a mat with four 3.5 cm tags around it, 6.5 cm
  # from its centre: outside the footprint of a cube placed on it (a tag under the stack would be
  # covered exactly when the target matters most), and inside the 12 cm the task keeps free.
  target:
    tags:
      - {id: 20, size: 0.035, T_obj_tag: {p: [0.065, 0.0, 0.0005]}}
      - {id: 21, size: 0.035, T_obj_tag: {p: [0.0, 0.065, 0.0005]}}
      - {id: 22, size: 0.035, T_obj_tag: {p: [-0.065, 0.0, 0.0005]}}
      - {id: 23, size: 0.035, T_obj_tag: {p: [0.0, -0.065, 0.0005]}}

fusion:
  max_tag_residual_px: 2.0
  refine: true

filter:
  window: 5
  min_observations: 3
  max_translation: 0.01
  max_rotation_deg: 5.0
  max_joint_deviation: 0.005
