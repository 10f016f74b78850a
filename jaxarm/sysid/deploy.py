"""Deprecated alias of ``jaxarm.deploy`` (the identify-then-deploy loop moved out of the library), kept for
one release: ``import jaxarm.sysid.deploy`` warns and gives ``jaxarm.deploy``'s public names, and
``python -m jaxarm.sysid.deploy CONFIG`` runs ``jaxarm-deploy CONFIG``.

The one module of the core library that imports an application (``tests/test_layering.py`` names it).
"""

import sys
import warnings

warnings.warn("jaxarm.sysid.deploy is deprecated; use jaxarm.deploy (the command: jaxarm-deploy, or "
              "python -m jaxarm.deploy)", DeprecationWarning, stacklevel=1 if __name__ == "__main__" else 2)

from jaxarm.deploy import *  # noqa: E402,F401,F403
from jaxarm.deploy import __all__  # noqa: E402,F401
from jaxarm.deploy.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(prog="python -m jaxarm.sysid.deploy"))
