# Real-robot perception config for StowObject (paper Sec. IV-E).
#   league-ms real StowObject --config configs/real/stow_object.yaml ...
# Loaded and validated by league_ms.perception.load_perception_config (unknown keys are errors;
# layout documented in configs/real/example_stack_three.yaml). Units: metres and degrees.
#
# Frames: "base" is the Panda's base (panda_link0), z up, the table top at z = 0. Each object's
# frame is the frame of the simulator entity of the same name (league_ms.real.bindings):
#   item0, item1        the centre of the box item (ManiSkill actor; x along its length);
#   cabinet0, cabinet1  the cabinet's root: the centre of the carcass bottom, z up, the drawer
#                       sliding out along -x (league_ms.envs.articulated.DrawerCabinetGeometry);
#   <cabinet>_drawer    its drawer joint: the extension (m) along -x of the carcass frame.
# The tag frame: origin at the centre of the black square, x right and y up on the upright
# printed tag, z out of the printed face; size = edge of the black square (printed with its
# white ring: size * 10 / 8). Tags printed from the official apriltag-imgs tag36h11 set.

task: StowObject

camera:
  name: scene_cam
  # A RealSense D435 colour stream at 1280x720 (use your camera's intrinsics).
  width: 1280
  height: 720
  K: [[910.0, 0.0, 639.5],
      [0.0, 910.0, 359.5],
      [0.0, 0.0, 1.0]]
  # High at the front-right corner of the table (seen from the robot: 0.87 m ahead, 0.65 m to
  # the right, 0.6 m up), looking down 42 deg at the items and both cabinets. Every tag here lies
  # flat or on an item side (item tops, carcass tops, drawer tabs): the two drawer fronts face
  # the robot and the side, where one camera could not see both. On a real setup, replace the
  # pose with your calibration (league_ms.perception.calibrate_extrinsic).
  T_base_cam:
    p: [0.865, -0.65, 0.60]
    rpy_deg: [-132.18, 0.0, 25.02]

detector:
  family: tag36h11
  tag_source: official
  quad_decimate: 1.0          # 2.4 cm tags are 25-35 px at 0.7-0.9 m
  quad_sigma: 0.0
  refine_edges: true
  decode_sharpening: 1.0      # sharpened bit samples: more blurred small tags decode
  threads: 1
  min_white_black_diff: 25    # libapriltag's 5 let sensor noise slow quad search 10-20x
  noise_white_black_factor: 6.0
  max_hamming: 2
  min_decision_margin: 80.0   # on the sharpened samples (~4.5x the margins at 0.25)
  min_side_px: 6.0
  max_reprojection_error_px: 1.0
  min_ambiguity_ratio: 3.0
  ambiguity_rotation_deg: 5.0
  refine_corners: true
  max_blur_cells: 0.9         # scale-aware: blur beyond sharp_edge_px, in tag cells
  sharp_edge_px: 1.3
  min_edge_contrast: 25.0
  min_contrast_ratio: 0.3     # weakest / strongest edge contrast: partly covered or shadowed
  corner_offset_px: -0.5

objects:
  # 10 x 3 x 3 cm bar: two 2.4 cm tags on top, one on each end and each long side.
  # Items rest on the table or on a drawer's tray floor (`drawers.*.floor`): fit over x, y, yaw.
  item0:
    resting: {bottom: -0.015, top: 0.015, half_xy: [0.05, 0.015]}
    tags:
      - {id: 30, size: 0.024, T_obj_tag: {p: [0.025, 0.0, 0.0152]}}
      - {id: 31, size: 0.024, T_obj_tag: {p: [-0.025, 0.0, 0.0152]}}
      - {id: 32, size: 0.024, T_obj_tag: {p: [0.0502, 0.0, 0.0], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 33, size: 0.024, T_obj_tag: {p: [0.0, 0.0152, 0.0], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 34, size: 0.024, T_obj_tag: {p: [-0.0502, 0.0, 0.0], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 35, size: 0.024, T_obj_tag: {p: [0.0, -0.0152, 0.0], rpy_deg: [90.0, 0.0, 0.0]}}
  # 6 x 4 x 3 cm block: a 3 cm tag on top, 2.4 cm ones on the sides.
  item1:
    resting: {bottom: -0.015, top: 0.015, half_xy: [0.03, 0.02]}
    tags:
      - {id: 40, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0152]}}
      - {id: 41, size: 0.024, T_obj_tag: {p: [0.0302, 0.0, 0.0], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 42, size: 0.024, T_obj_tag: {p: [0.0, 0.0202, 0.0], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 43, size: 0.024, T_obj_tag: {p: [-0.0302, 0.0, 0.0], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 44, size: 0.024, T_obj_tag: {p: [0.0, -0.0202, 0.0], rpy_deg: [90.0, 0.0, 0.0]}}
  # Carcass tops (15 x 26 cm, 5.5 cm high): two 5 cm tags each, clear of the drawer's path.
  # The carcasses stand on the table (frame at the carcass bottom): fit over (x, y, yaw) only.
  cabinet0:
    resting: {bottom: 0.0, top: 0.055, half_xy: [0.075, 0.13]}
    tags:
      - {id: 50, size: 0.050, T_obj_tag: {p: [0.02, 0.06, 0.0552]}}
      - {id: 51, size: 0.050, T_obj_tag: {p: [0.02, -0.06, 0.0552]}}
  cabinet1:
    resting: {bottom: 0.0, top: 0.055, half_xy: [0.075, 0.13]}
    tags:
      - {id: 52, size: 0.050, T_obj_tag: {p: [0.02, 0.06, 0.0552]}}
      - {id: 53, size: 0.050, T_obj_tag: {p: [0.02, -0.06, 0.0552]}}

# Each drawer carries a 4 cm tag on a small L-bracket screwed to its front beside the handle
# (y = 8.5 cm, the handle spans +-5 cm), facing up 6 cm above the table: higher than the
# carcass (5.5 cm), so it is never hidden by it, and outside the carcass at every extension.
# Poses are in the cabinet frame at extension 0; the extension grows along -x.
drawers:
  cabinet0_drawer:
    parent: cabinet0
    tag: {id: 60, size: 0.040, T_parent_tag: {p: [-0.110, 0.085, 0.060]}}
    axis: [-1.0, 0.0, 0.0]
    # the tray floor's top (what stowed items stand on) at extension 0, in the cabinet frame
    floor: {height: 0.014, centre_xy: [-0.007, 0.0], half_xy: [0.06, 0.1]}
    limits: [0.0, 0.14]
    max_off_axis: 0.01
    max_rotation_deg: 5.0
  cabinet1_drawer:
    parent: cabinet1
    tag: {id: 61, size: 0.040, T_parent_tag: {p: [-0.110, 0.085, 0.060]}}
    axis: [-1.0, 0.0, 0.0]
    # the tray floor's top (what stowed items stand on) at extension 0, in the cabinet frame
    floor: {height: 0.014, centre_xy: [-0.007, 0.0], half_xy: [0.06, 0.1]}
    limits: [0.0, 0.14]
    max_off_axis: 0.01
    max_rotation_deg: 5.0

fusion:
  max_tag_residual_px: 2.0
  refine: true
  corner_sigma_px: 0.15
  blur_sigma_per_px: 0.1
  max_position_std: 0.003
  max_rotation_std_deg: 1.0   # ... or this (deg), free (6-DoF) estimates ...
  max_resting_yaw_std_deg: 1.2  # ... and this yaw (deg) on a support (tuned on the bench)

support:
  enabled: true
  table_z: 0.0
  max_height_gap: 0.012       # bottom within this of a surface = resting on it ...
  height_gap_sigmas: 3.0      # ... and within this many sigma of the estimate's height
  min_height_gap: 0.002
  max_tilt_deg: 25.0
  footprint_margin: 0.005
  max_residual_px: 1.0
  hidden_supports: true       # may rest on an object this frame does not resolve

filter:
  window: 5
  min_observations: 3
  max_translation: 0.01
  max_rotation_deg: 5.0
  max_joint_deviation: 0.005
