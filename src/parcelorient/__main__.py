import sys

from parcelorient.cli import main

sys.exit(main())
