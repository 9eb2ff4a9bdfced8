"""FMI 3.0 FMU: the orbit + relative-motion plant. Ports and behaviour: models.components.PlantComponent."""

from fmus.slave import ComponentSlave3
from models.components import PlantComponent


class RelativeMotionPlant(ComponentSlave3):
    component = PlantComponent
