type: circles
rows: 6
cols: 5
spacing_mm: 10.0   # 10 units (physical pitch undocumented)
