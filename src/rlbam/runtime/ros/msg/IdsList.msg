# hri_msgs/IdsList: the ids (face, body, voice or person) tracked now.
#
# Field layout of hri_msgs/IdsList from ROS4HRI's hri_msgs, ROS 1 line, version 0.9.0
# (https://github.com/ros4hri/hri_msgs, msg/IdsList.msg), BSD licence (package.xml).
# Only the fields and constants matter on the wire (they fix the MD5 sum that publishers
# and subscribers must agree on); these comments are rlbam's own. rlbam builds a Python
# class from this file at run time (rlbam.runtime.hri_msgs) when hri_msgs is not installed.
std_msgs/Header header
string[] ids
