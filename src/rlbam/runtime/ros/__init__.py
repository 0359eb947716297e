"""The ROS shells around the ROS-free runtime: the ROS 1 node for ARI (ROS4HRI in, ``/look_at``
out), its options, the ROS4HRI -> scene mapping, the simulated ROS4HRI publisher, bags (ROS 1 and
ROS 2, through ``rosbags``), RViz markers and the hri_msgs definitions.

Layer 6, with :mod:`rlbam.runtime`: may import it, :mod:`rlbam.agents` (policy files),
:mod:`rlbam.world` and :mod:`rlbam.files`. rospy is imported only inside the functions that talk
to ROS, so the rest runs without it (bags through ``rosbags``).
"""
