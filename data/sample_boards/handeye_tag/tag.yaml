{type: apriltag, family: 36h11, id: 3, tag_size_m: 0.048}
