"""Systems as data: SSP reading and writing, validation, typed parameter values, loading and packing.

:mod:`.spec`
    the system as read (:class:`SystemSpec`, components, connections, bindings) and
    :class:`SystemSpecError`, which lists every problem found;
:mod:`.ssd`
    the SSP 1.0 reader (:func:`read_system`, ``.ssd`` or ``.ssp``) and writer (:func:`write_ssd`);
:mod:`.parameters`
    ``--set`` texts and bindings parsed and checked once, into typed :class:`ParameterValue` s;
:mod:`.validation`
    the system against its FMUs' model descriptions, before any step;
:mod:`.loading`
    :func:`load_system`: name or file to one :class:`System` that owns its temporary folders;
:mod:`.pack`
    :func:`pack`: a system as a self-contained SSP archive.
"""

from .loading import (DEFAULT_FMU_DIR, System, load_system, project_fmus, read_spec, resolve_fmu_argument,
                      resolve_sources)
from .pack import pack, write_ssp
from .parameters import ParameterValue, Setting, convert, parse_binding
from .spec import ComponentSpec, ConnectionSpec, Parameter, SystemSpec, SystemSpecError, base_type
from .ssd import read_system, write_ssd
from .validation import Validation, replace_component, validate

__all__ = ["DEFAULT_FMU_DIR", "ComponentSpec", "ConnectionSpec", "Parameter", "ParameterValue", "Setting", "System",
           "SystemSpec", "SystemSpecError", "Validation", "convert", "load_system", "project_fmus", "pack",
           "parse_binding", "read_spec", "read_system", "replace_component", "resolve_fmu_argument",
           "resolve_sources", "base_type", "validate", "write_ssd", "write_ssp"]
