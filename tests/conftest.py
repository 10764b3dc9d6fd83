import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
os.environ.pop("RERUN", None)  # RERUN=off would silently disable recordings under test
# Headless (no display), the rendering tests need MuJoCo's EGL backend, chosen before
# mujoco is first imported: the README's test command then passes as pasted.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
