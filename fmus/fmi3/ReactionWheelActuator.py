"""FMI 3.0 FMU: the reaction-wheel assembly. Ports and behaviour: models.components.ReactionWheelComponent."""

from fmus.slave import ComponentSlave3
from models.components import ReactionWheelComponent


class ReactionWheelActuator(ComponentSlave3):
    component = ReactionWheelComponent
