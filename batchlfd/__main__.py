import sys

from batchlfd.cli import entry

sys.exit(entry())
