import sys

from fuzzyjax.cli.main import main

sys.exit(main())
