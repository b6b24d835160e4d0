import sys

from fcu.app import main

sys.exit(main())
