model: opencv
# robot_cal_tools camera_intr_calibrated.yaml (Kinect RGB), no distortion
camera_matrix: [[542.324, 0, 320.474], [0, 543.515, 226.039], [0, 0, 1]]
