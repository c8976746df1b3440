# Desired rate of one contact's coordinates, eq. (13).
uint8 finger                          # finger number, 1..3
float64[5] contact_coordinate_rates   # d(eta_i)/dt = (d alpha_o (2), d psi, d alpha_f (2)) [rad/s]
