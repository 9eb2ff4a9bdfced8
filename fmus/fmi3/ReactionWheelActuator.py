"""FMI 3.0 FMU: the reaction-wheel assembly. Ports and behaviour: models.components.ReactionWheelComponent."""

from fmus.slave3 import ComponentSlave3, Fmi3Slave
from models.components import ReactionWheelComponent


class ReactionWheelActuatorFmi3(ComponentSlave3, Fmi3Slave):  # Fmi3Slave named: pythonfmu3 finds the FMU class by it
    component = ReactionWheelComponent
