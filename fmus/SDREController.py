"""FMU: the SDRE position and attitude controller. Ports and behaviour: models.components.SDREControllerComponent."""

from fmus.slave import ComponentSlave
from models.components import SDREControllerComponent


class SDREController(ComponentSlave):
    component = SDREControllerComponent
