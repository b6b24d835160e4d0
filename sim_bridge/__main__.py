import sys

from sim_bridge.app import main

sys.exit(main())
