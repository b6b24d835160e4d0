"""``mars-sitl bench``: the speed figures, measured against a floor in the same run.

``floor`` is the floor (two processes exchanging one lockstep step's frames with pymavlink's
stock codec); ``cli`` runs it, the lockstep flights and the in-process runner, and prints the
figures. Start with ``cli``.
"""
