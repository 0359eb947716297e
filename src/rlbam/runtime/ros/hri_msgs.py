"""The ROS4HRI message classes the bridge uses: hri_msgs/IdsList, Gesture and Expression.

On a robot with ROS4HRI (PAL's ARI has it) the installed ``hri_msgs`` package is used, so the
MD5 sums are by construction those of the robot's publishers. Where it is not installed (here:
Debian's ROS 1 has no hri_msgs) the classes are generated at run time from the definitions
in ``msg/`` beside this file with ``genpy.dynamic.generate_dynamic(core_type, msg_cat)``,
where ``msg_cat`` is the message text followed by each dependency's text after a line of 80
``=`` and ``MSG: pkg/Type`` (the ``gendeps --cat`` layout).

Needs genpy and std_msgs (ROS 1), so it runs under the ROS Python only.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

MSG_DIR = Path(__file__).with_name("msg")
NAMES: tuple[str, ...] = ("IdsList", "Gesture", "Expression")
_SEPARATOR = "\n" + "=" * 80 + "\n"
#: The ROS 1 MD5 sums of hri_msgs 0.9's messages, as code generated from the upstream package
#: for other client libraries (roslisp, rosnodejs, rosserial) records them; the bundled
#: definitions must reproduce them exactly, or a robot's publishers will refuse the connection.
EXPECTED_MD5: dict[str, str] = {
    "IdsList": "84a63f55b5676f78b625e8a8bb809fe5",
    "Gesture": "c64cc745a3c18d0a7abe6aed5be4f345",
    "Expression": "c0f698742672d3238cdc31c07c7d835b",
}


def definition(name: str) -> str:
    """The bundled ``.msg`` text of ``hri_msgs/<name>``."""
    path = MSG_DIR / f"{name}.msg"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: the bundled hri_msgs definition is missing (install rlbam from its source tree, "
            "e.g. pip install --no-deps -e ., or install ROS4HRI's hri_msgs)"
        )
    return path.read_text()


def _header_text() -> str:
    from std_msgs.msg import Header

    return Header._full_text


def generate(name: str):
    """A class for ``hri_msgs/<name>`` generated from the bundled definition."""
    from genpy.dynamic import generate_dynamic

    text = definition(name)
    msg_cat = text.rstrip("\n") + "\n"
    if "Header header" in text:
        msg_cat += _SEPARATOR + "MSG: std_msgs/Header\n" + _header_text()
    classes = generate_dynamic(f"hri_msgs/{name}", msg_cat)
    return classes[f"hri_msgs/{name}"]


def load(prefer_installed: bool = True) -> SimpleNamespace:
    """``ns.IdsList``, ``ns.Gesture``, ``ns.Expression`` and ``ns.source`` (where they came from).

    ``prefer_installed=False`` always uses the bundled definitions.
    """
    if prefer_installed:
        try:
            import hri_msgs.msg as installed  # type: ignore[import-not-found]

            classes = {name: getattr(installed, name) for name in NAMES}
        except (ImportError, AttributeError):
            pass
        else:
            return SimpleNamespace(source=f"installed hri_msgs ({Path(installed.__file__).parent})", **classes)
    return SimpleNamespace(source=f"bundled definitions ({MSG_DIR}), generated with genpy.dynamic",
                           **{name: generate(name) for name in NAMES})


def md5sums(ns: SimpleNamespace) -> dict[str, str]:
    return {name: getattr(ns, name)._md5sum for name in NAMES}
