description: paper 1, Fig 6 (section 5) at 100 mm per unit, a 200 mm box; made by calib_synth.slit.write_samples
units: mm
robot_from_ref: [[0, -1, 0, 1500], [1, 0, 0, 200], [0, 0, 1, -750], [0, 0, 0, 1]]
sensors:
  - name: s1
    plane: [0, 1, 0, -100]
    line: [[200, 50, 0], [200, 150, 0]]
  - name: s2
    plane: [1, 0, 0, -100]
    line: [[50, 200, 0], [150, 200, 0]]
  - name: s3
    plane: [1, 0, 0, -100]
    line: [[50, 0, 0], [150, 0, 0]]
  - name: s4
    plane: [0, 0, 1, 100]
    line: [[200, 0, -150], [200, 0, -50]]
