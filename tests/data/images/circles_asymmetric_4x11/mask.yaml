type: acircles
rows: 11
cols: 4
spacing_mm: 5.0    # OpenCV squareSize: same-row pitch 10 units (physical pitch undocumented)
