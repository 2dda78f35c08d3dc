import sys

from exploregs.cli import main

sys.exit(main())
