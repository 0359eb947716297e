<?xml version="1.0"?>
<!-- The rlbam gaze node with every parameter of python -m rlbam.runtime.ros.bridge (see its help); the
     decision core's settings have the names and defaults of rlbam.runtime.option_table (rlbam run's too:
     tests/test_option_table.py checks this file against it).
     ROS_PACKAGE_PATH=/path/to/rlbam roslaunch rlbam gaze.launch policy:=policy.npz [rviz:=true]
     No catkin build: scripts/gaze_node runs the node under the ROS Python ($RLBAM_ROS_PYTHON, else
     $RLBAM_ROS_VENV or ~/.venvs/rlbam-ros, else /usr/bin/python3) with this checkout's src/. -->
<launch>
  <arg name="policy" doc="the exported policy (.npz); a relative path is looked for where roslaunch was started, then in ROS_HOME"/>
  <arg name="tracked_topic" default="/humans/bodies/tracked" doc="hri_msgs/IdsList of the tracked ids: /humans/bodies/tracked or /humans/persons/tracked"/>
  <arg name="frame_prefix" default="" doc="TF frame of an id = prefix + id (empty: body_ for bodies, person_ for persons)"/>
  <arg name="base_frame" default="base_link" doc="the robot frame positions are looked up in, and the frame of /look_at and the markers"/>
  <arg name="rate" default="30.0" doc="decisions per second (the paper's 30)"/>
  <arg name="entering_s" default="2.0" doc="a newly tracked id is 'entering' this long"/>
  <arg name="leaving_s" default="1.0" doc="a lost id stays, 'leaving', this long before its slot frees"/>
  <arg name="cue_timeout_s" default="1.0" doc="a gesture or expression holds this long after its last message"/>
  <arg name="leaving_speed" default="0.3" doc="moving away faster than this (m/s) counts as 'leaving'"/>
  <arg name="object_frame" default="" doc="TF frame of the object of joint attention (empty: no object)"/>
  <arg name="look_at_topic" default="/look_at" doc="where the gaze point goes (ARI's gaze manager follows /look_at)"/>
  <arg name="decision_topic" default="/rlbam/decision" doc="the decision record as JSON (std_msgs/String)"/>
  <arg name="scene_topic" default="/rlbam/world/scene" doc="the perceived scene of each tick as JSON (std_msgs/String)"/>
  <arg name="markers_topic" default="/rlbam/markers" doc="visualization_msgs/MarkerArray for RViz"/>
  <arg name="min_confidence" default="0.6" doc="oversight flag below this softmax confidence (paper: 0.60)"/>
  <arg name="min_margin" default="1.5" doc="oversight flag below this Q-margin (paper: 1.5)"/>
  <arg name="stale_s" default="0.5" doc="no tracked-ids message for this long: scanning gaze, source stale (0: never)"/>
  <arg name="scan_period_s" default="6.0" doc="scanning gaze: seconds per left-right sweep"/>
  <arg name="scan_amplitude_deg" default="30.0" doc="scanning gaze: azimuth amplitude in degrees"/>
  <arg name="steady" default="true" doc="gaze stability and cue filter on (docs/design.md#gaze-stability); false: the raw policy"/>
  <arg name="dwell_s" default="1.5" doc="seconds on a target before an ordinary challenger may take over"/>
  <arg name="confirm_ticks" default="12" doc="a challenger must be the policy's choice this many ticks in a row"/>
  <arg name="switch_margin" default="5.0" doc="a challenger this much better in Q wins at once (0: off)"/>
  <arg name="cut_window_s" default="1.0" doc="a person entering or starting to speak cuts the dwell within this many seconds"/>
  <arg name="confirm_frames" default="2" doc="cue filter: a new activity counts once this many frames in a row report it"/>
  <arg name="smoothing" default="0.35" doc="cue filter: weight of the newest position/orientation in its moving average (1: none)"/>
  <arg name="coast_frames" default="4" doc="cue filter: a person missing from at most this many frames is kept"/>
  <arg name="look_at_deadband" default="0.0" doc="skip /look_at when the target is unchanged and moved less than this (m; 0: every tick)"/>
  <arg name="stats_period_s" default="10.0" doc="statistics to rosout every this many seconds, and at shutdown (0: at shutdown only)"/>
  <arg name="disable_attention_manager" default="false" doc="first set ARI's attention manager to DISABLED"/>
  <arg name="bundled_msgs" default="false" doc="use rlbam's bundled hri_msgs definitions even if hri_msgs is installed"/>
  <arg name="exit_after" default="0.0" doc="shut down after this many seconds (0: run until stopped)"/>
  <arg name="view" default="false" doc="serve the live view on http://127.0.0.1:view_port/ (docs/robot.md)"/>
  <arg name="view_port" default="8765" doc="the live view's port on 127.0.0.1 (0: any free port)"/>
  <arg name="view_truth_topic" default="/rlbam/sim/truth" doc="the live view's true target (rlbam ros-sim publishes it; empty: none)"/>
  <arg name="node_name" default="rlbam_gaze" doc="the node's name"/>
  <arg name="rviz" default="false" doc="also start RViz with rviz/rlbam.rviz"/>

  <node pkg="rlbam" type="gaze_node" name="$(arg node_name)" output="screen" required="true">
    <!-- roslaunch starts the node in ROS_HOME: tell it where roslaunch was started, for a relative policy:= -->
    <env name="RLBAM_LAUNCH_DIR" value="$(optenv PWD)"/>
    <param name="policy" type="str" value="$(arg policy)"/>
    <param name="tracked_topic" type="str" value="$(arg tracked_topic)"/>
    <param name="frame_prefix" type="str" value="$(arg frame_prefix)"/>
    <param name="base_frame" type="str" value="$(arg base_frame)"/>
    <param name="rate" type="double" value="$(arg rate)"/>
    <param name="entering_s" type="double" value="$(arg entering_s)"/>
    <param name="leaving_s" type="double" value="$(arg leaving_s)"/>
    <param name="cue_timeout_s" type="double" value="$(arg cue_timeout_s)"/>
    <param name="leaving_speed" type="double" value="$(arg leaving_speed)"/>
    <param name="object_frame" type="str" value="$(arg object_frame)"/>
    <param name="look_at_topic" type="str" value="$(arg look_at_topic)"/>
    <param name="decision_topic" type="str" value="$(arg decision_topic)"/>
    <param name="scene_topic" type="str" value="$(arg scene_topic)"/>
    <param name="markers_topic" type="str" value="$(arg markers_topic)"/>
    <param name="min_confidence" type="double" value="$(arg min_confidence)"/>
    <param name="min_margin" type="double" value="$(arg min_margin)"/>
    <param name="stale_s" type="double" value="$(arg stale_s)"/>
    <param name="scan_period_s" type="double" value="$(arg scan_period_s)"/>
    <param name="scan_amplitude_deg" type="double" value="$(arg scan_amplitude_deg)"/>
    <param name="steady" type="bool" value="$(arg steady)"/>
    <param name="dwell_s" type="double" value="$(arg dwell_s)"/>
    <param name="confirm_ticks" type="int" value="$(arg confirm_ticks)"/>
    <param name="switch_margin" type="double" value="$(arg switch_margin)"/>
    <param name="cut_window_s" type="double" value="$(arg cut_window_s)"/>
    <param name="confirm_frames" type="int" value="$(arg confirm_frames)"/>
    <param name="smoothing" type="double" value="$(arg smoothing)"/>
    <param name="coast_frames" type="int" value="$(arg coast_frames)"/>
    <param name="look_at_deadband" type="double" value="$(arg look_at_deadband)"/>
    <param name="stats_period_s" type="double" value="$(arg stats_period_s)"/>
    <param name="disable_attention_manager" type="bool" value="$(arg disable_attention_manager)"/>
    <param name="bundled_msgs" type="bool" value="$(arg bundled_msgs)"/>
    <param name="exit_after" type="double" value="$(arg exit_after)"/>
    <param name="view" type="bool" value="$(arg view)"/>
    <param name="view_port" type="int" value="$(arg view_port)"/>
    <param name="view_truth_topic" type="str" value="$(arg view_truth_topic)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rlbam_rviz" args="-d $(find rlbam)/rviz/rlbam.rviz -f $(arg base_frame)"/>
</launch>
