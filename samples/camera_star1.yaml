# Photometrics Star I (Willson's Tsai code), image centre of NCC_CD.DAT
model: tsai
ncx: 576            # sensor elements per line
nfx: 576            # frame-buffer pixels per line
sensor_dx_mm: 0.023 # d_x'
sensor_dy_mm: 0.023 # d_y
sx: 1.0
cx: 262.0
cy: 212.0
focal_mm: 70.0      # used only with --fix-focal
