model: opencv
# industrial_calibration test_set_charuco cal_data.yaml: AVT Mako Gig-E intrinsics (calibrated), no distortion model
camera_matrix: [[1352.02747, 0, 789.67065], [0, 1356.14287, 627.2995], [0, 0, 1]]
