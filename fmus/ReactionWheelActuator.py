"""FMU: the reaction-wheel actuator. Ports and behaviour: models.components.ReactionWheelComponent."""

from fmus.slave import ComponentSlave
from models.components import ReactionWheelComponent


class ReactionWheelActuator(ComponentSlave):
    component = ReactionWheelComponent
