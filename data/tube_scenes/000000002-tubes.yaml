seed: 20261215
index: 2
tubes:
- top_centre_cam_m: [0.016208, 0.038782, 0.330271]
  radius_m: 0.00767
  top_height_m: 0.087783
  visible_top_px: 142
- top_centre_cam_m: [0.007913, 0.018829, 0.338379]
  radius_m: 0.00704
  top_height_m: 0.081185
  visible_top_px: 118
- top_centre_cam_m: [-0.01309, 0.003245, 0.320235]
  radius_m: 0.00757
  top_height_m: 0.104078
  visible_top_px: 145
- top_centre_cam_m: [-0.018943, -0.017548, 0.333388]
  radius_m: 0.007688
  top_height_m: 0.091812
  visible_top_px: 139
- top_centre_cam_m: [-0.025831, -0.037984, 0.344402]
  radius_m: 0.007952
  top_height_m: 0.08195
  visible_top_px: 139
- top_centre_cam_m: [-0.005045, 0.051273, 0.330404]
  radius_m: 0.006696
  top_height_m: 0.098673
  visible_top_px: 106
- top_centre_cam_m: [-0.029004, 0.0139, 0.331398]
  radius_m: 0.008435
  top_height_m: 0.102578
  visible_top_px: 165
- top_centre_cam_m: [-0.052078, -0.000973, 0.308978]
  radius_m: 0.007462
  top_height_m: 0.130275
  visible_top_px: 142
- top_centre_cam_m: [-0.049848, -0.024543, 0.338824]
  radius_m: 0.00777
  top_height_m: 0.099255
  visible_top_px: 131
T_world_cam:
- [-0.251226, 0.927741952, 0.276007912, -0.116413225]
- [0.866703283, 0.342569525, -0.362590044, 0.122528156]
- [-0.430941894, 0.148124917, -0.890139367, 0.383010149]
- [0.0, 0.0, 0.0, 1.0]
