%YAML 1.2
---
image_width: 382
image_height: 288
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 383.08673427747277, 0., 190.5, 0., 418.20636638531846, 143.5,
       0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
