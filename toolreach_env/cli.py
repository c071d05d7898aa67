"""``python -m toolreach_env.cli``: the ``toolreach`` command (:mod:`toolreach_env.benchmark.cli`).

Kept so that the module path of the first release still runs the command; the world's own
modules never import it.
"""

import sys

from toolreach_env.benchmark.cli import main

if __name__ == "__main__":
    sys.exit(main())
