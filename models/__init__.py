"""Vehicle models as data (MJCF). ``CAR_XML`` is the path of the passenger car."""

from importlib import resources
from pathlib import Path

CAR_XML = Path(str(resources.files("models") / "car.xml"))
