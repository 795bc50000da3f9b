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
  quad_decimate: 1.0          # 2.4 cm side tags are 16-55 px at 0.55-0.9 m; decimation misses some
  quad_sigma: 0.0
  refine_edges: true
  decode_sharpening: 1.0      # sharpened bit samples: more blurred small tags decode
  threads: 1
  min_white_black_diff: 25    # libapriltag's 5 let sensor noise slow quad search 10-20x
  noise_white_black_factor: 6.0  # ... and this keeps noisier frames as fast (6 x noise sigma)
  max_hamming: 2              # small and blurred tags decode with 1-2 bit errors
  min_decision_margin: 80.0   # on the sharpened samples (~4.5x the margins at 0.25)
  min_side_px: 6.0            # a foreshortened top tag still fixes the yaw; uncertainty decides
  max_reprojection_error_px: 1.0
  min_ambiguity_ratio: 3.0    # below: the tag alone cannot tell its tilt from the mirror image
  ambiguity_rotation_deg: 5.0
  refine_corners: true
  max_blur_cells: 0.9         # blur beyond a sharp edge (sharp_edge_px), in cells of the tag:
  sharp_edge_px: 1.3          # scale-aware (tuned on `league-ms bench perception`, see docs)
  min_edge_contrast: 25.0
  min_contrast_ratio: 0.3     # weakest / strongest edge contrast: partly covered or shadowed
  corner_offset_px: -0.5
  # Motion-blur retry (league_ms.perception.deblur): measure the frame's blur stroke on its
  # decoded tags, Wiener-deconvolve around them and detect again where an object is missing.
  # On the hard bench it finds 71 -> 84 % of the 5 px blurred object-frames with no pose beyond
  # the bound, at 10.8-14.4 ms CPU per 1280x720 frame on one thread; with the blind retry below,
  # 93 % (seed 0 and held out), +1.4-1.8 ms at 5 px (docs/benchmarks.md).
  deblur: true
  deblur_max_px: 7.0          # 11x11 kernels: 20 px tags still have enough pixels to fit one
  deblur_ref_min_side_px: 16.0  # the ~20 px tags of far views measure the stroke to ~5 deg
  deblur_roi_sides: 2.0       # around each decoded tag: its cube and the one stacked on it
  deblur_min_edge_blur_px: 1.0  # no fit when every reference tag's edges look sharp
  deblur_small_max_px: 6.0    # 16-17 px tags: a 9x9 footprint when the 11x11 one does not fit
  # Blind retry: no accepted tag of >= 16 px to measure the blur on. Deconvolve the region of
  # highest local contrast under stroke hypotheses (4 and 5.5 px x 6 directions, the 2 whose
  # result has the most isotropic gradients), measure the stroke on a tag decoded there, then
  # retry as above with the measured stroke (only that pass gives poses).
  deblur_blind: true
  deblur_blind_regions: 1
  deblur_blind_region_frac: 0.125  # 160 px at 1280
  deblur_blind_rank_frac: 0.075   # its middle ranks the hypotheses
  deblur_blind_tries: 2
  deblur_blind_min_px: 4.0
  deblur_blind_max_px: 5.5
  deblur_blind_length_step_px: 1.5
  deblur_blind_angle_step_deg: 30.0
  deblur_blind_max_isotropy: 0.65  # sharp frames' strongest regions read ~0.84, 5 px blur ~0.44

# 4 cm cubes: a 3 cm tag on the top and a 2.4 cm one on each side face (whichever faces the
# camera after a random yaw). The side tags sit 4 mm below the face centre: in a stack, the cube
# above (turned by another yaw) overhangs the top of the faces below it, and at 45 deg of relative
# yaw hid the upper rows of centred 3 cm tags from this camera (the bottom cube of 12 rendered
# towers was lost 6 times with those, once with these).
objects:
  cube1:
    resting: {bottom: -0.02, top: 0.02, half_xy: [0.02, 0.02]}
    tags:
      - {id: 0, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0202]}}
      - {id: 1, size: 0.024, T_obj_tag: {p: [0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 2, size: 0.024, T_obj_tag: {p: [0.0, 0.0202, -0.004], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 3, size: 0.024, T_obj_tag: {p: [-0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 4, size: 0.024, T_obj_tag: {p: [0.0, -0.0202, -0.004], rpy_deg: [90.0, 0.0, 0.0]}}
  cube2:
    resting: {bottom: -0.02, top: 0.02, half_xy: [0.02, 0.02]}
    tags:
      - {id: 5, size: 0.030, T_obj_tag: {p: [0.0, 0.0, 0.0202]}}
      - {id: 6, size: 0.024, T_obj_tag: {p: [0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, 90.0]}}
      - {id: 7, size: 0.024, T_obj_tag: {p: [0.0, 0.0202, -0.004], rpy_deg: [90.0, 0.0, 180.0]}}
      - {id: 8, size: 0.024, T_obj_tag: {p: [-0.0202, 0.0, -0.004], rpy_deg: [90.0, 0.0, -90.0]}}
      - {id: 9, size: 0.024, T_obj_tag: {p: [0.0, -0.0202, -0.004], rpy_deg: [90.0, 0.0, 0.0]}}
  cube3:
    resting: {bottom: -0.02, top: 0.02, half_xy: [0.02, 0.02]}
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
    resting: {bottom: 0.0, top: 0.0, half_xy: [0.03, 0.03]}
    tags:
      - {id: 20, size: 0.035, T_obj_tag: {p: [0.065, 0.0, 0.0005]}}
      - {id: 21, size: 0.035, T_obj_tag: {p: [0.0, 0.065, 0.0005]}}
      - {id: 22, size: 0.035, T_obj_tag: {p: [-0.065, 0.0, 0.0005]}}
      - {id: 23, size: 0.035, T_obj_tag: {p: [0.0, -0.065, 0.0005]}}

fusion:
  max_tag_residual_px: 2.0
  refine: true
  corner_sigma_px: 0.15       # corner noise of a sharp tag (measured 0.09-0.12 px on renders)
  blur_sigma_per_px: 0.1      # + this per pixel of blur beyond sharp
  max_position_std: 0.003     # refuse estimates less certain than this (m) ...
  max_rotation_std_deg: 1.0   # ... or this (deg), free (6-DoF) estimates ...
  max_resting_yaw_std_deg: 1.2  # ... and this yaw (deg) on a support (tuned on the bench)

# Cubes and the target mat rest on the table or on each other (`resting` above: bottom, top and
# top-face half extents in the object frame). Their pose is then fit over (x, y, yaw) only, on
# the table (z = table_z) or on the top of the object under them: one small side tag is enough.
support:
  enabled: true
  table_z: 0.0                # the table top in the base frame (the base stands on it)
  max_height_gap: 0.012       # estimate's bottom within this of a surface = resting on it ...
  height_gap_sigmas: 3.0      # ... and within 3 sigma of its height (a cube held 4 mm up is not)
  min_height_gap: 0.002
  max_tilt_deg: 25.0
  footprint_margin: 0.005
  max_residual_px: 1.0        # else the corners say it is not resting (held, tipped)
  hidden_supports: true       # may rest on an object this frame does not resolve

filter:
  window: 5
  min_observations: 3
  max_translation: 0.01
  max_rotation_deg: 5.0
  max_joint_deviation: 0.005
