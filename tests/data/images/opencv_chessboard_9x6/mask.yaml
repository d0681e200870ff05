type: chessboard
rows: 6      # inner corners
cols: 9
spacing_mm: 25.0   # square_size 0.025 (m) in left_intrinsics.yml
