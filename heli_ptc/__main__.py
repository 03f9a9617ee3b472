"""``python -m heli_ptc``: the command line, the same as the console command ``heli``.

See :mod:`heli_ptc.tools.heli` for the subcommands and exit codes.
"""

from __future__ import annotations

import sys

from heli_ptc.tools.heli import main

if __name__ == "__main__":
    sys.exit(main())
