"""SSP 1.0 export and import of a :class:`~harness.cosim.system.System`.

An SSP package written by :func:`write_ssp` is a zip holding

``SystemStructure.ssd``
    one ``ssd:Component`` per instance (type ``application/x-fmu-sharedlibrary``,
    source ``resources/<file>.fmu``) with an ``ssd:Connector`` for every FMU
    variable the system uses (connected, or given a start value), typed
    ``ssc:Real`` (with ``unit`` where the FMU declares one) / ``ssc:Integer`` /
    ``ssc:Boolean`` / ``ssc:String``; the ``ssd:Connections``; ``ssd:Units``
    (the FMUs' unit definitions); and ``ssd:DefaultExperiment`` with
    ``startTime``/``stopTime`` and the step size as the OSP annotation
    ``<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
    <osp:FixedStepAlgorithm baseStepSize="..."/></osp:Algorithm></ssc:Annotation>``,
    and (when given) our own ``<ssc:Annotation type="pmarm.experiment"><pmarm:Experiment
    coupling="..." transient="..."/></ssc:Annotation>``, read back by
    :func:`read_pmarm_experiment` (the harness's master algorithm and the summary's window).
``parameters/<instance>.ssv``
    the instance's start values as an SSP 1.0 ``ssv:ParameterSet`` named
    :data:`PARAMETER_SET_NAME`, referenced from the component through
    ``<ssd:ParameterBindings><ssd:ParameterBinding source="parameters/<instance>.ssv"/>``.
``resources/<file>.fmu``
    the FMUs.

Why this layout (checked in the engines' sources and by running them):

* libcosim 0.11 (``cosim/ssp/ssp_parser.cpp``, ``ssp_loader.cpp``) reads only
  *component-level* ``ssd:ParameterBindings`` (``source`` file relative to the
  .ssd, or inline ``ssd:ParameterValues``), with bare variable names; it
  ignores the ``prefix`` attribute and system-level bindings.  Without
  explicit set name it applies the first set of every component.  Values are
  applied only to variables of causality parameter or input (others: a logged
  warning, value dropped) — so :func:`write_ssp` refuses start values for
  other causalities.  It takes the step size only from the
  ``osp:FixedStepAlgorithm`` annotation (without it
  ``cosim_ssp_execution_create`` has no algorithm); the stop time is not used.
* Ecos 0.7 (``ecos/ssp/ssp.cpp``, ``ssp_loader.cpp``) also reads only
  component-level bindings with bare names, requires ``version="1.0"`` and the
  file name ``SystemStructure.ssd``, groups the sets of all components by their
  ``ssv:ParameterSet`` ``name`` and applies a set only when that name is given to
  ``init()``; it never reads the step size from the SSP (it is an argument of
  ``ecos_simulation_create_from_ssp``).  Hence one set name for all components.
* Both match XML prefixes literally (boost property_tree / pugixml), so the
  files use exactly the prefixes ``ssd``, ``ssc``, ``ssv`` and ``osp`` (and ``pmarm``
  for our annotation, which both skip: they look only for the OSP type).

:func:`read_ssp` parses namespace-aware (any prefixes) and is the inverse of
:func:`write_ssp`.
"""
from __future__ import annotations

from .common import (
    NS_OSP, NS_PMARM, NS_SSC, NS_SSD, NS_SSV, OSP_ANNOTATION_TYPE, PARAMETER_SET_NAME, PMARM_ANNOTATION_TYPE, SSD_NAME,
)
from .read import open_ssd, parameter_set_names, read_experiment, read_model_descriptions, read_pmarm_experiment, read_ssp
from .write import write_ssp

__all__ = [
    "NS_OSP", "NS_PMARM", "NS_SSC", "NS_SSD", "NS_SSV", "OSP_ANNOTATION_TYPE", "PARAMETER_SET_NAME",
    "PMARM_ANNOTATION_TYPE", "SSD_NAME", "open_ssd", "read_ssp", "read_experiment", "read_pmarm_experiment",
    "parameter_set_names", "read_model_descriptions", "write_ssp",
]
