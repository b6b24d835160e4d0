"""Flight-control unit of mars-sitl: references, the flatness FESO controller and its baselines."""
