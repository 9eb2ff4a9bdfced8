"""FMI 3.0 FMU: the orbit + relative-motion plant. Ports and behaviour: models.components.PlantComponent."""

from fmus.slave3 import ComponentSlave3, Fmi3Slave
from models.components import PlantComponent


class RelativeMotionPlantFmi3(ComponentSlave3, Fmi3Slave):  # Fmi3Slave named: pythonfmu3 finds the FMU class by it
    component = PlantComponent
