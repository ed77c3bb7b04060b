"""C FMUs built on demand: a model folder (model.toml + model.c) into an FMI 2.0 or 3.0 FMU.

- :mod:`.model`: the model's variables read from model.toml, and the C header made from them;
- :mod:`.description`: modelDescription.xml (FMI 2.0 and FMI 3.0) from the same variables;
- :mod:`.build`: ``cc`` on the framework (``framework/``: cfmu.c, fmi2.c, fmi3.c) and the
  model, zipped into an FMU cached by content.

The tests' models live in tests/cfmus/, the packaged example of a user's own controller in
harness/examples/own_controller/.
"""
from .build import OWN_CONTROLLER, build_fmu
from .model import CfmuError, load_model

__all__ = ["build_fmu", "load_model", "CfmuError", "OWN_CONTROLLER"]
