# The tactile contacts of all fingers at one sample.
std_msgs/Header header                # stamp: time of sample k; frame_id: world frame of the points
uint64 sample                         # control sample k (eq. (11)) the contacts belong to
Contact[] contacts                    # one per finger, in finger order
