<?xml version="1.0"?>
<package format="2">
  <name>rlbam</name>
  <version>0.1.0</version>
  <description>
    RLBAM gaze for social robots: a ROS 1 node that turns ROS4HRI perception into gaze targets
    on /look_at with an exported reinforcement-learning policy (launch/gaze.launch, rviz/rlbam.rviz).
    No catkin build: point ROS_PACKAGE_PATH at this checkout.
  </description>
  <maintainer email="rlbam@example.org">rlbam developers</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosbag</exec_depend>
</package>
