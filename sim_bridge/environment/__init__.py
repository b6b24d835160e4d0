"""The Mars air around the vehicle: mean wind, Dryden turbulence, gust events.

``gust_profile`` is the gust-profile file format (bundled profiles in ``gust_profiles/``);
``gusts`` turns a profile into the wind at the rotor, block by block; ``colored_noise`` is
the exact discretisation of the filters behind turbulence and navigation errors.

May import ``sim_bridge.common`` only. Start with ``gusts``.
"""
