# One fingertip's tactile contact with the object, as a fingertip tactile sensor reports it.
# Frames: "world" is the frame_id of the enclosing ContactArray header (the palm/world frame,
# REP 103: x forward, y left, z up); "fingertip" is the finger's tip frame (site finger<i>_tip,
# origin at the centre of the tip hemisphere); "contact" has its origin at the contact point,
# z along the inward normal (into the object) and x, y tangent to the surfaces.

uint8 finger                          # finger number, 1..3 (Finger One, Two, Three)
bool in_contact                       # true while the fingertip touches the object
uint8 object_patch                    # patch of the object's surface alpha_o is on (index into
                                      # cosam_core ObjectModel.surface().patches; 0 on the ball)

geometry_msgs/Point point_world       # contact point [m], world frame
geometry_msgs/Vector3 normal_world    # unit inward contact normal (into the object), world frame
geometry_msgs/Point point_fingertip   # contact point [m], fingertip frame
geometry_msgs/Vector3 normal_fingertip  # unit inward contact normal, fingertip frame

# Force the fingertip applies to the object [N], contact frame: x, y tangential, z normal
# (x_i of eq. (1) and (3); z >= 0 while pressing).
geometry_msgs/Vector3 force_contact

# Contact coordinates eta_i = (alpha_o (2), psi, alpha_f (2)) of eq. (8)-(9):
# alpha_o = the contact on the object in the chart of patch object_patch, object frame, in the
#   patch's units (the ball: latitude, longitude [rad]; a flat or cylinder patch: m and rad),
# psi = contact angle between the x axes of the two contact frames [rad],
# alpha_f = (latitude, longitude) of the contact on the fingertip hemisphere, fingertip frame
#   [rad].
float64[5] contact_coordinates

float64 friction_use                  # ||f_t|| / (mu f_n) [-]; 1 means at the cone boundary
float64 slip_speed                    # tangential sliding speed of tip over object [m/s]
