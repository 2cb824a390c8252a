import sys

from shapeclone.cli import main

sys.exit(main())
