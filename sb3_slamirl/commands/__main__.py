"""``python -m sb3_slamirl.commands``: the ``slamirl`` console script."""

import sys

from sb3_slamirl.commands import main

sys.exit(main())
