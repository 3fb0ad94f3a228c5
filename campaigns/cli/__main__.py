"""`python -m campaigns.cli ARGS` is `bridgead ARGS`."""

import sys

from campaigns.cli.main import main

sys.exit(main())
