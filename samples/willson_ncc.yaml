# From Willson's NCCAL.LOG (Tsai-method-v3.0b3). P_cam = R P_world + T, R = Rz Ry Rx.
generating:
  f_mm: 70.0
  kappa1: -6.0e-4
  T_mm: [-100.0, -85.0, 2000.0]
  R_deg: [30.0, 1.0, 2.0]        # Rx, Ry, Rz
  sx: 1.0
basic:                            # "Non-coplanar calibration (Tz, f, kappa1 optimization)", Cx, Cy = 258, 204
  f_mm: 68.168628
  kappa1: -6.039083e-04
  T_mm: [-97.408705, -79.794913, 1946.629897]
  R_deg: [29.843070, 1.103189, 2.001919]
  sx: 1.000158
full:                             # "Non-coplanar calibration (full optimization)", Cx, Cy = 262.410939, 212.453329
  f_mm: 69.974574
  kappa1: -6.067097e-04
  T_mm: [-100.268888, -85.323235, 1999.761873]
  R_deg: [29.993684, 1.001943, 2.005366]
  sx: 1.000175
