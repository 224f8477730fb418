# The cell's calibration target: 9 x 7 inner corners (10 x 8 squares), 20 mm squares.
type: checkerboard
inner_corners: [9, 7]
square_size_m: 0.02
