"""FMI 3.0 FMU: ideal attitude thrusters (drop-in for ReactionWheelActuator). Ports and behaviour: models.components.ThrusterComponent."""

from fmus.slave3 import ComponentSlave3, Fmi3Slave
from models.components import ThrusterComponent


class ThrusterActuatorFmi3(ComponentSlave3, Fmi3Slave):  # Fmi3Slave named: pythonfmu3 finds the FMU class by it
    component = ThrusterComponent
