# hri_msgs/Gesture: the symbolic gesture recognised from a body
# (published on /humans/bodies/<body_id>/gesture, REP-155).
#
# Field layout and constants of hri_msgs/Gesture from ROS4HRI's hri_msgs, ROS 1 line,
# version 0.9.0 (https://github.com/ros4hri/hri_msgs, msg/Gesture.msg), BSD licence
# (package.xml). The fields and constants fix the MD5 sum and must stay as they are; the
# comments are rlbam's own. (The ROS 2 releases 2.x add more gestures and a handedness
# field: a different message, which a ROS 1 robot does not publish.)
std_msgs/Header header

uint8 HANDS_ON_FACE = 1
uint8 ARMS_CROSSED = 2
uint8 LEFT_HAND_RAISED = 3
uint8 RIGHT_HAND_RAISED = 4
uint8 BOTH_HANDS_RAISED = 5
uint8 WAVING = 6

uint8 OTHER = 0

uint8 gesture
