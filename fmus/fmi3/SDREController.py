"""FMI 3.0 FMU: the SDRE position and attitude controller. Ports and behaviour: models.components.SDREControllerComponent."""

from fmus.slave import ComponentSlave3
from models.components import SDREControllerComponent


class SDREController(ComponentSlave3):
    component = SDREControllerComponent
