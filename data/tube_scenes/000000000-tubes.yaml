seed: 20261215
index: 0
tubes:
- top_centre_cam_m: [-0.008144, -0.027911, 0.386229]
  radius_m: 0.00808
  top_height_m: 0.125424
  visible_top_px: 130
- top_centre_cam_m: [-0.015311, -0.007498, 0.398719]
  radius_m: 0.008169
  top_height_m: 0.114614
  visible_top_px: 123
- top_centre_cam_m: [0.014017, -0.022011, 0.385508]
  radius_m: 0.007784
  top_height_m: 0.129808
  visible_top_px: 119
- top_centre_cam_m: [0.00487, -0.003362, 0.412522]
  radius_m: 0.008263
  top_height_m: 0.104235
  visible_top_px: 116
- top_centre_cam_m: [0.00273, 0.021531, 0.38812]
  radius_m: 0.006525
  top_height_m: 0.130926
  visible_top_px: 82
T_world_cam:
- [0.677883358, -0.735162877, 0.003114118, 0.001320104]
- [-0.722843027, -0.667283869, -0.179527703, 0.068594735]
- [0.134060104, 0.119447824, -0.983747989, 0.509801154]
- [0.0, 0.0, 0.0, 1.0]
