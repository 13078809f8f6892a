%YAML:1.0
---
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.2015e+02, 0., 6.3950e+02, 0., 9.1990e+02, 3.5925e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.1e-01, 9.0e-02, 1.0e-03, -2.0e-03, -3.0e-02 ]
