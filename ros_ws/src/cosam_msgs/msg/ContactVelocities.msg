# Desired contact velocities of all fingers from the contact motion generator, eq. (13).
std_msgs/Header header                # stamp: time of sample k; frame_id: object frame
uint64 sample                         # control sample k they were computed from
bool baseline                         # true when contact motion is off (eq. (10) baseline)
ContactVelocity[] contacts            # one per finger, in finger order
