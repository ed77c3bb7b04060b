"""fmus: the three co-simulation units over pmarm_models (FMI 2.0 and 3.0 editions), and their build.

Runtime modules (bundled into every FMU, standard library + pmarm_models + pythonfmu):
``parameters`` (dataclasses ⇄ FMU parameters, start values), ``interface`` (every
variable of each unit: units, descriptions, ranges, ModelStructure dependencies),
``_slave`` (the FMI plumbing shared by the adapters) and the adapters
``pmarm_plant`` (PMArmPlant), ``sliding_mode_controller`` (SlidingModeController),
``trajectory_source`` (TrajectorySource); inside an FMU they and pmarm_models and
pythonfmu live under names private to the build (see ``bundle``). The FMI 3.0 editions
also carry ``_slave3`` (the adapters under pythonfmu3's method names). Build time only:
``build`` (lxml), ``build3`` (the FMI 3.0 modelDescription), ``mdtext``, ``bundle``
(private names, reproducible archive) and ``native`` (the shims for non-Python hosts).

Nothing is imported here, so that importing a runtime module stays cheap; the one
functions, :func:`unit_entry` and :func:`point_packages`, are what an FMU's entry module calls.
"""


def unit_entry(namespace: dict, module: str, name: str, packages: tuple[str, ...]) -> None:
    """Bind the adapter ``module.name`` into an FMU's entry module (``namespace``), importing
    only from the folders that exist now.

    Units of one build share their private ``packages`` in a process (same names, same
    bytes). A host may delete a unit's folder after use (fmpy.simulate_fmu does), so a
    package first imported from there would look for its other modules in a folder that
    is gone. Each instantiation therefore points every package already imported at the
    folders of sys.path that hold it now (the instantiating unit's resources first:
    pythonfmu puts them at the front), then imports the adapter from there.
    """
    import importlib

    point_packages(packages)
    slave = importlib.import_module(module.rsplit(".", 1)[0] + "._slave")
    slave.pythonfmu_entry(namespace, module, name)


def point_packages(packages: tuple[str, ...]) -> None:
    """Point every one of ``packages`` already imported at the folders of sys.path that hold
    it now (see :func:`unit_entry`; the FMI 3.0 entry modules call it before their imports)."""
    import os
    import sys

    for package in packages:
        loaded = sys.modules.get(package)
        if loaded is not None and isinstance(getattr(loaded, "__path__", None), list):
            folders = [os.path.join(d, package) for d in sys.path if isinstance(d, str) and d]
            found = list(dict.fromkeys(f for f in folders if os.path.isdir(f)))
            if found:
                loaded.__path__[:] = found
