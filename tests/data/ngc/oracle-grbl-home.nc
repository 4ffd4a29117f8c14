$H
(grbl: home, then a laser contour; $ lines are grbl settings)
G21 G90
M4 S0
G0 X5 Y5
G1 X25 F1200 S800
G1 Y25
G1 X5
G1 Y5
M5
G0 X0 Y0
