"""FMI 3.0 FMU: ideal attitude thrusters (drop-in for ReactionWheelActuator). Ports and behaviour: models.components.ThrusterComponent."""

from fmus.slave import ComponentSlave3
from models.components import ThrusterComponent


class ThrusterActuator(ComponentSlave3):
    component = ThrusterComponent
