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

Nothing is imported here, so that importing a runtime module stays cheap.
"""
