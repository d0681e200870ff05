type: circles
rows: 10
cols: 10
spacing_mm: 25.4   # cal_data.yaml: spacing 0.0254 m
origin_dot: true
