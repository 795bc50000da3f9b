# Perception config for a StackThreeAtTarget-like scene (documented example; the task configs
# configs/real/<task>.yaml follow this layout). Loaded by
#   league_ms.perception.load_perception_config("configs/real/example_stack_three.yaml")
# Units: metres and degrees. Unknown keys are errors. Every pose is either a 4x4 matrix (nested
# lists) or {p: [x, y, z]} with at most one of q: [w, x, y, z] (unit quaternion, SAPIEN order) or
# rpy_deg: [roll, pitch, yaw] (R = Rz(yaw) Ry(pitch) Rx(roll)).
#
# Frames: "base" is the robot base. The tag frame has its origin at the centre of the black
# square, x to the right and y up on the upright printed tag, z out of the printed face.
# A tag's size is the edge of its black square (apriltag_ros convention); the printed square
# with its white ring is size * 10 / 8.

task: StackThreeAtTarget

camera:
  name: scene_cam
  width: 1280
  height: 720
  # OpenCV convention (pixel centres at integer coordinates), e.g. from cv2.calibrateCamera or
  # the RealSense factory calibration; 3x3 nested or 9 numbers row-major.
  K: [[910.0, 0.0, 639.5],
      [0.0, 910.0, 359.5],
      [0.0, 0.0, 1.0]]
  # OpenCV distortion: k1 k2 p1 p2 k3 (4, 5, 8, 12 or 14 numbers; omit for none).
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  # Pose of the optical frame (x right, y down, z forward) in the base frame, from
  # league_ms.perception.calibrate_extrinsic (ExtrinsicCalibration.as_config_pose()).
  # This one: 0.9 m in front of the base, 0.6 m up, looking back at the table 40 deg down.
  T_base_cam:
    p: [0.90, 0.0, 0.60]
    rpy_deg: [-130.0, 0.0, 90.0]

detector:
  family: tag36h11
  tag_source: official        # official (apriltag-imgs) | opencv (cv2.aruco images, rotated 180)
  quad_decimate: 1.0          # 2.0 is ~3x faster but misses small tags (< ~40 px)
  quad_sigma: 0.0
  refine_edges: true
  decode_sharpening: 1.0      # sharpened bit samples: more blurred small tags decode
  threads: 1
  min_white_black_diff: 25    # libapriltag quad search skips flatter tiles (noise costs 10-20x)
  noise_white_black_factor: 6.0  # raised per frame to this many times the image noise sigma
  max_hamming: 2              # bit errors corrected (tag36h11 codes are 11 bits apart)
  min_decision_margin: 80.0   # on the sharpened samples (~4.5x the margins at 0.25)
  min_side_px: 6.0            # the pose uncertainty (fusion) decides whether small tags suffice
  max_reprojection_error_px: 1.0
  min_ambiguity_ratio: 3.0    # err(2nd IPPE pose) / err(best) below this: the tag is ambiguous,
  ambiguity_rotation_deg: 5.0 # (if the poses differ by more than this); alone it is refused
  refine_corners: true        # blur-robust edge re-fit (league_ms/perception/corners.py)
  max_blur_cells: 0.9         # reject tags blurred (beyond sharp_edge_px) over this part of a cell
  sharp_edge_px: 1.3          # width of an in-focus edge on this camera, px
  min_edge_contrast: 25.0
  min_contrast_ratio: 0.3     # weakest / strongest edge contrast: partly covered or shadowed
  corner_offset_px: -0.5      # libapriltag pixel centres are at +0.5

# Rigid objects: each lists its tags and each tag's pose in the object frame (T_obj_tag).
# 4 cm cubes (object frame at the cube centre) with a 3 cm tag on the top face and one on the
# +x face; more tags per object = joint PnP, no pose flips, and still seen if one is occluded.
# `resting` (optional): the object stands upright on the table or on another object; bottom and
# top are z of its bottom and top faces in its frame, half_xy the half extents of its top face.
# Its pose is then fit over (x, y, yaw) on that support (see `support` below).
objects:
  cube_red:
    resting: {bottom: -0.02, top: 0.02, half_xy: [0.02, 0.02]}
    tags:
      - {id: 0, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0201]}}
      - {id: 1, size: 0.030, T_obj_tag: {p: [0.0201, 0.0, 0.0], rpy_deg: [90.0, 0.0, 90.0]}}
  cube_green:
    resting: {bottom: -0.02, top: 0.02, half_xy: [0.02, 0.02]}
    tags:
      - {id: 2, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0201]}}
      - {id: 3, size: 0.030, T_obj_tag: {p: [0.0201, 0.0, 0.0], rpy_deg: [90.0, 0.0, 90.0]}}
  cube_blue:
    resting: {bottom: -0.02, top: 0.02, half_xy: [0.02, 0.02]}
    tags:
      - {id: 4, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0201]}}
      - {id: 5, size: 0.030, T_obj_tag: {p: [0.0201, 0.0, 0.0], rpy_deg: [90.0, 0.0, 90.0]}}
  # The target region: a flat marker lying on the table, frame at the marker centre.
  target:
    resting: {bottom: 0.0, top: 0.0, half_xy: [0.03, 0.03]}
    tags:
      - {id: 10, size: 0.050, T_obj_tag: {p: [0.0, 0.0, 0.0005]}}

# Drawers (used by StowObject-like tasks): a tag on the drawer front, measured in the frame of
# its parent (a tagged cabinet object, or the base when parent is omitted) at joint position 0;
# the joint position is the tag's displacement along `axis`.
# drawers:
#   drawer:
#     parent: cabinet
#     tag: {id: 20, size: 0.040, T_parent_tag: {p: [0.2001, 0.0, 0.1], rpy_deg: [90.0, 0.0, 90.0]}}
#     axis: [1.0, 0.0, 0.0]
#     limits: [0.0, 0.25]
#     max_off_axis: 0.01        # m; farther off the axis line = a wrong detection
#     max_rotation_deg: 5.0

fusion:
  max_tag_residual_px: 2.0    # a tag reprojecting worse under the joint pose is inconsistent
  refine: true
  corner_sigma_px: 0.15       # corner noise of a sharp tag, px (pose uncertainty) ...
  blur_sigma_per_px: 0.1      # ... plus this per px of blur beyond sharp_edge_px
  max_position_std: 0.003     # refuse estimates less certain than this (m) ...
  max_rotation_std_deg: 1.0   # ... or this (deg), free (6-DoF) estimates ...
  max_resting_yaw_std_deg: 1.2  # ... and this yaw (deg) on a support (tuned on the bench)

support:
  enabled: true               # fit `resting` objects over (x, y, yaw) on their support
  table_z: 0.0                # height of the table top in the base frame, m
  max_height_gap: 0.012       # bottom within this of a surface = resting on it ...
  height_gap_sigmas: 3.0      # ... and within this many sigma of the estimate's height
  min_height_gap: 0.002       # allowed however certain the estimate (table flatness)
  max_tilt_deg: 25.0          # a more tilted estimate is not tried (held, tipped)
  footprint_margin: 0.005     # slack of "centre over the lower object's top face", m
  max_residual_px: 1.0        # corners must fit the constrained pose this well (RMS per tag)
  hidden_supports: true       # may rest on an object this frame does not resolve

filter:
  window: 5                   # frames per estimate
  min_observations: 3         # consistent frames needed, else the object is reported missing
  max_translation: 0.01       # outlier gates vs. the robust reference
  max_rotation_deg: 5.0
  max_joint_deviation: 0.005
