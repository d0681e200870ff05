# cal_data.yaml target_finder: CharucoGridTargetFinder rows 7, cols 5 (5 x 7 squares), chessboard_dim 0.036195 m,
# aruco_marker_dim 0.018256 m, dictionary 10 = DICT_6X6_250. Board frame: OpenCV >= 4.6 (origin top-left, z into
# the board); upstream's legacy frame is p_new = diag(1,-1,-1) p_old + (0, 253.365, 0) mm (SOURCE.txt).
type: charuco
rows: 7
cols: 5
square_mm: 36.195
marker_mm: 18.256
dictionary: DICT_6X6_250
