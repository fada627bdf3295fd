"""`python -m deorbit_guidance.cli ...`: the same as `deorbit ...`."""
import sys

from deorbit_guidance.cli.main import main

sys.exit(main())
