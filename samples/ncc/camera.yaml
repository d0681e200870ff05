# calib render --preset tsai-ncc --seed 1: the true camera
model: tsai
ncx: 576
nfx: 576
sensor_dx_mm: 0.023
sensor_dy_mm: 0.023
sx: 1.0
cx: 262.0
cy: 212.0
focal_mm: 70.0
kappa1: -0.0006
