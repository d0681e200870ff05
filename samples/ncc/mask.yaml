# calib render --preset tsai-ncc
type: circles
rows: 10
cols: 10
spacing_mm: 20.0
origin_dot: true
world_from_mask:
- - 1.0
  - 0.0
  - 0.0
  - 10.0
- - 0.0
  - -1.0
  - 0.0
  - 190.0
- - 0.0
  - 0.0
  - -1.0
  - 0.0
- - 0.0
  - 0.0
  - 0.0
  - 1.0
shots:
  z00.png:
  - 0.0
  - 0.0
  - 0.0
  z20.png:
  - 0.0
  - 0.0
  - 20.0
  z40.png:
  - 0.0
  - 0.0
  - 40.0
