import sys

from batchlfd.cli import main

sys.exit(main())
