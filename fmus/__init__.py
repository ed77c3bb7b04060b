"""fmus: the three FMI 2.0 co-simulation units over pmarm_models, and their build.

Runtime modules (bundled into every FMU, standard library + pmarm_models + pythonfmu):
``parameters`` (dataclasses ⇄ FMU parameters, start values), ``interface`` (every
variable of each unit: units, descriptions, ranges, ModelStructure dependencies),
``_slave`` (the FMI plumbing shared by the adapters) and the adapters
``pmarm_plant`` (PMArmPlant), ``sliding_mode_controller`` (SlidingModeController),
``trajectory_source`` (TrajectorySource); inside an FMU they and pmarm_models and
pythonfmu live under names private to the build (see ``bundle``). Build time only:
``build`` (lxml), ``bundle`` (private names, reproducible archive) and ``native`` (the
shim for non-Python hosts).

Nothing is imported here, so that importing a runtime module stays cheap; the one
function, :func:`unit_entry`, is what an FMU's entry module calls.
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
    import os
    import sys

    for package in packages:
        loaded = sys.modules.get(package)
        if loaded is not None and isinstance(getattr(loaded, "__path__", None), list):
            folders = [os.path.join(d, package) for d in sys.path if isinstance(d, str) and d]
            found = list(dict.fromkeys(f for f in folders if os.path.isdir(f)))
            if found:
                loaded.__path__[:] = found
    slave = importlib.import_module(module.rsplit(".", 1)[0] + "._slave")
    slave.pythonfmu_entry(namespace, module, name)
