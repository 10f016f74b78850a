"""``python -m jaxarm.deploy``: the ``jaxarm-deploy`` command (``jaxarm.deploy.cli``)."""

import sys

from jaxarm.deploy.cli import main

sys.exit(main(prog="python -m jaxarm.deploy"))
