"""``rlbam ros-sim``: a simulator scenario published as ROS4HRI perception and TF, in real time.

Drives the gaze node without a robot: the same topics the node reads (the tracked ids,
``/humans/voices/<id>/is_speaking``, ``/humans/bodies/<id>/gesture``,
``/humans/faces/<id>/expression``, TF ``<prefix><id>`` in the base frame), from any
scenario of ``rlbam simulate``, with a seed, the perception-noise model and optionally looped::

    roscore &
    roslaunch rlbam gaze.launch policy:=dql.npz &
    rlbam ros-sim --scenario multiparty --seconds 60 --miss-rate 0.03 --loop

It also publishes the simulator's true target (the EA argmax of the noise-free scene) as JSON on
``/rlbam/sim/truth`` (``{"t": ..., "truth": "person2"}``), for a live view or a recording.
The messages come from :class:`rlbam.runtime.ros.sim_perception.SimPerception` (transport-free).
Runs under the ROS Python, like the node.
"""

from __future__ import annotations

import argparse
import json
import sys

from rlbam.runtime.ros.options import PARAM_DEFAULTS, not_ros_python_message


def build_parser() -> argparse.ArgumentParser:
    from rlbam.world.simulator import SCENARIOS

    p = argparse.ArgumentParser(prog="rlbam ros-sim", description=(
        "Publish a simulated scenario as ROS4HRI perception (hri_msgs, std_msgs/Bool) and TF, in real time, "
        "for the rlbam gaze node."))
    p.add_argument("--scenario", default="multiparty", choices=sorted(SCENARIOS), help="the simulator scenario (default multiparty)")
    p.add_argument("--seconds", type=float, default=60.0, help="length of the scenario (default 60)")
    p.add_argument("--seed", type=int, default=0, help="the scenario's and the noise's seed (default 0)")
    p.add_argument("--persons", type=int, help="persons in the scenario (default: the scenario's)")
    p.add_argument("--miss-rate", type=float, default=0.0, help="perception noise: a person missed in this share of frames")
    p.add_argument("--distance-sigma", type=float, default=0.0, help="perception noise: position error SD (m)")
    p.add_argument("--activity-confusion", type=float, default=0.0, help="perception noise: share of wrong cue readings")
    p.add_argument("--orientation-sigma", type=float, default=0.0, help="perception noise: orientation error SD (deg)")
    p.add_argument("--loop", action="store_true", help="start the scenario again when it ends (stop with Ctrl-C)")
    p.add_argument("--rate", type=float, default=PARAM_DEFAULTS["rate"], help="frames per second (default 30, the simulator's)")
    p.add_argument("--tracked-topic", default=PARAM_DEFAULTS["tracked_topic"], help="the tracked ids' topic (default /humans/bodies/tracked)")
    p.add_argument("--frame-prefix", default="", help="TF frame of an id = prefix + id (default body_, or person_ with persons)")
    p.add_argument("--base-frame", default=PARAM_DEFAULTS["base_frame"], help="the frame of the TF transforms (default base_link)")
    p.add_argument("--object-frame", default="", help="also publish the object's TF frame under this name (default: none)")
    p.add_argument("--truth-topic", default="/rlbam/sim/truth", help="the true target as JSON (default /rlbam/sim/truth; '' : off)")
    p.add_argument("--node-name", default="rlbam_sim", help="ROS node name (default rlbam_sim)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        import rospy
    except ImportError:
        print(not_ros_python_message(argv).replace("rlbam.runtime.ros.bridge", "rlbam.runtime.ros.sim")
              .replace("rlbam ros:", "rlbam ros-sim:"), file=sys.stderr)
        return 2
    args = build_parser().parse_args(rospy.myargv(argv=["ros_sim", *argv])[1:])
    import tf2_ros
    from geometry_msgs.msg import TransformStamped
    from std_msgs.msg import Bool, String

    from rlbam.world.perception import PerceptionNoise
    from rlbam.runtime.ros import hri_msgs
    from rlbam.runtime.ros.sim_perception import SimPerception
    from rlbam.runtime.sources import simulated_perception
    from rlbam.world.saliency import ground_truth
    from rlbam.world.scene import TARGETS
    from rlbam.world.simulator import simulate

    if not args.rate > 0:
        print(f"error: --rate: must be > 0 (got {args.rate})", file=sys.stderr)
        return 2
    try:
        noise = PerceptionNoise(args.miss_rate, args.distance_sigma, args.activity_confusion, args.orientation_sigma)
        perceived = simulated_perception(args.scenario, args.seconds, args.seed, noise, args.persons)
        truth = [TARGETS[ground_truth(s)] for s in simulate(args.scenario, args.seconds, args.seed, n_persons=args.persons)]
    except ValueError as exc:
        name, _, rest = str(exc).partition(":")
        print(f"error: --{name.replace('_', '-').replace('n-persons', 'persons')}:{rest}", file=sys.stderr)
        return 2
    prefix = args.frame_prefix or ("person_" if "/persons/" in args.tracked_topic else "body_")
    sim = SimPerception(prefix, args.object_frame)
    rospy.init_node(args.node_name, disable_signals=False)
    hri = hri_msgs.load()
    tracked = rospy.Publisher(args.tracked_topic, hri.IdsList, queue_size=10)
    truth_pub = rospy.Publisher(args.truth_topic, String, queue_size=10) if args.truth_topic else None
    pubs: dict[str, object] = {}
    tf = tf2_ros.TransformBroadcaster()

    def pub(topic: str, cls, latch: bool = False):
        if topic not in pubs:
            pubs[topic] = rospy.Publisher(topic, cls, queue_size=10, latch=latch)
        return pubs[topic]

    rospy.loginfo(f"rlbam ros-sim: {args.scenario}, {args.seconds:g} s, seed {args.seed}, noise {noise.describe()}, "
                  f"{args.rate:g} Hz -> {args.tracked_topic}, TF {prefix}<id> in {args.base_frame}"
                  + (", looped" if args.loop else ""))
    rate = rospy.Rate(args.rate)
    loop = 0
    while not rospy.is_shutdown():
        for scene, true_target in zip(perceived, truth):
            if rospy.is_shutdown():
                break
            frame = sim.frame(scene)
            stamp = rospy.Time.now()
            msg = hri.IdsList(ids=frame.tracked)
            msg.header.stamp = stamp
            tracked.publish(msg)
            for pid, state in frame.speaking.items():
                pub(f"/humans/voices/{pid}/is_speaking", Bool, latch=True).publish(Bool(data=state))
            for pid, code in frame.gestures.items():
                g = hri.Gesture(gesture=code)
                g.header.stamp = stamp
                pub(f"/humans/bodies/{pid}/gesture", hri.Gesture).publish(g)
            for pid, expression in frame.expressions.items():
                e = hri.Expression(expression=expression, confidence=0.9)
                e.header.stamp = stamp
                pub(f"/humans/faces/{pid}/expression", hri.Expression).publish(e)
            transforms = []
            for child, (xyz, q) in frame.transforms.items():
                t = TransformStamped()
                t.header.stamp = stamp
                t.header.frame_id = args.base_frame
                t.child_frame_id = child
                t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = xyz
                t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = q
                transforms.append(t)
            if transforms:
                tf.sendTransform(transforms)
            if truth_pub is not None:
                truth_pub.publish(String(data=json.dumps({"t": round(scene.t + loop * args.seconds, 6), "truth": true_target})))
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                break
        loop += 1
        if not args.loop:
            break
    return 0


if __name__ == "__main__":
    sys.exit(main())
