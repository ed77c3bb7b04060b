"""The co-simulation core, split by concept as libcosim splits an engine.

- :mod:`.slave`: what the execution drives (the Slave protocol, VariableInfo);
- :mod:`.fmi`, :mod:`.fmi3`: FMI 2.0 and FMI 3.0 slaves on fmpy (and :func:`.fmi3.open_slave`,
  which picks one) — the only modules of the core that import fmpy;
- :mod:`.system`: components, connections, the time grid; :mod:`.checks`: their checks
  and the dependency order of the connections;
- :mod:`.algorithms`: Gauss–Seidel and Jacobi as strategies;
- :mod:`.execution`: initialization and the stepping loop;
- :mod:`.observers`: the recorder (the Result) and progress.
"""
