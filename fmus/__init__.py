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

Nothing is imported here, so that importing a runtime module stays cheap.
"""
