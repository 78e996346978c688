"""Regenerate ``src/quadlab/control/fl/_generated.py`` from the symbolic FL derivation.

Usage: ``python scripts/generate_fl_laws.py [--check] [--output PATH]``. The same as
``python -m quadlab.control.fl.generate``; see that module for what is generated.
"""

import sys

from quadlab.control.fl.generate import main

if __name__ == "__main__":
    sys.exit(main())
