"""FMU: the orbit + relative-motion plant. Ports and behaviour: models.components.PlantComponent."""

from fmus.slave import ComponentSlave
from models.components import PlantComponent


class RelativeMotionPlant(ComponentSlave):
    component = PlantComponent
