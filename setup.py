"""setuptools hook (the project's metadata is pyproject.toml's): ship the top-level examples/,
launch/ and rviz/ folders inside the wheel as rlbam/share/NAME. The source tree keeps them at its
top, where the ROS package (package.xml) and the docs expect them; rlbam.files.share finds either."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHARED = ("examples", "launch", "rviz")


class BuildPyWithShare(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):  # an editable install reads them from the tree
            return
        root = Path(__file__).resolve().parent
        for name in SHARED:
            if (root / name).is_dir():
                shutil.copytree(root / name, Path(self.build_lib) / "rlbam" / "share" / name, dirs_exist_ok=True,
                                ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".*"))


setup(cmdclass={"build_py": BuildPyWithShare})
