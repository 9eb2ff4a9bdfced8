"""FMI 3.0 FMU: the SDRE position and attitude controller. Ports and behaviour: models.components.SDREControllerComponent."""

from fmus.slave3 import ComponentSlave3, Fmi3Slave
from models.components import SDREControllerComponent


class SDREControllerFmi3(ComponentSlave3, Fmi3Slave):  # Fmi3Slave named: pythonfmu3 finds the FMU class by it
    component = SDREControllerComponent
