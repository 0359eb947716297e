"""PAL's attention manager on ARI: set it to DISABLED so that it does not compete with the
rlbam node for the head (see :mod:`rlbam.runtime.ros.bridge`, "ARI's attention manager")."""

from __future__ import annotations

ATTENTION_MANAGER_SERVICE = "/attention_manager/set_policy"
ATTENTION_MANAGER_TYPES = ("attention_manager_msgs/SetPolicy", "attention_manager/SetPolicy")


def disable_attention_manager(service: str = ATTENTION_MANAGER_SERVICE, timeout: float = 3.0) -> tuple[bool, str]:
    """Set PAL's attention manager to DISABLED. Returns (done, what happened)."""
    import rospy

    try:
        rospy.wait_for_service(service, timeout=timeout)
    except rospy.ROSException:
        return False, (
            f"attention manager: {service} is not available (waited {timeout:g} s), so nothing was disabled. "
            "On ARI it is served by PAL's attention_manager node; elsewhere there may be no attention "
            "manager at all. If another node publishes on /look_at, the gaze will alternate between it and rlbam."
        )
    by_hand = (f"disable it by hand: rosservice call {service} 0 \"\" (check the fields with "
               f"rosservice info {service} and rossrv show <type>)")
    srv_type = None
    try:
        import rosservice

        srv_type = rosservice.get_service_type(service)
    except Exception as exc:  # noqa: BLE001 - any failure to probe is reported, not raised
        rospy.logwarn(f"attention manager: could not read the type of {service}: {exc}")
    cls = None
    import roslib.message

    for candidate in ([srv_type] if srv_type else []) + [t for t in ATTENTION_MANAGER_TYPES if t != srv_type]:
        try:
            cls = roslib.message.get_service_class(candidate)
        except Exception:  # noqa: BLE001
            cls = None
        if cls is not None and (srv_type is None or cls._type == srv_type):
            break
        cls = None
    if cls is None:
        return False, (f"attention manager: {service} exists (type {srv_type or 'unknown'}) but its Python "
                       f"definitions are not importable in this Python; {by_hand}")
    request = cls._request_class()
    if "policy" not in request.__slots__:
        return False, (f"attention manager: {cls._type}'s request has no 'policy' field "
                       f"(fields: {', '.join(request.__slots__)}); {by_hand}")
    request.policy = getattr(request, "DISABLED", 0)
    try:
        response = rospy.ServiceProxy(service, cls)(request)
    except (rospy.ServiceException, rospy.ROSException) as exc:
        return False, f"attention manager: calling {service} failed ({exc}); {by_hand}"
    return True, f"attention manager: {service} ({cls._type}) set to DISABLED (policy {request.policy}); response: {str(response).strip() or 'empty'}"
