"""FMU: ideal thrusters, drop-in for ReactionWheelActuator. Ports and behaviour: models.components.ThrusterComponent."""

from fmus.slave import ComponentSlave
from models.components import ThrusterComponent


class ThrusterActuator(ComponentSlave):
    component = ThrusterComponent
