; A 3D printer's first layer: E words, printer M codes, G92 E0
(oracle-args: --ignore-extra-axes)
(oracle-strip: E)
M104 S200
M140 S60
G21
G90
M82
G92 E0
G1 Z0.3 F3000
G1 X10 Y10 F3000
G1 X50 Y10 E2.0 F1200
G1 X50 Y50 E4.0
G1 X10 Y50 E6.0
G1 X10 Y10 E8.0
G92 E0
G1 Z5 F3000
M107
M84
