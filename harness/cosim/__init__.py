"""The co-simulation core, split by concept as libcosim splits an engine.

- :mod:`.slave`: what the execution drives (the Slave protocol, VariableInfo);
- :mod:`.fmi`: FMI 2.0 slaves on fmpy — the only module of the core that imports fmpy;
- :mod:`.system`: components, connections, the time grid; :mod:`.checks`: their checks
  and the dependency order of the connections;
- :mod:`.algorithms`: Gauss–Seidel and Jacobi as strategies;
- :mod:`.execution`: initialization and the stepping loop;
- :mod:`.observers`: the recorder (the Result) and progress.
"""
