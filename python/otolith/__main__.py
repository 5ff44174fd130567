"""``python -m otolith`` is the ``otolith`` command."""
import sys

from .cli import main

sys.exit(main())
