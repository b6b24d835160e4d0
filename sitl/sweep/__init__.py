"""``mars-sitl sweep``: Monte Carlo campaigns on a Dask cluster.

``campaign`` is the campaign file and its draws (bundled ones in ``campaigns/``), ``runner``
the tasks and the cluster, ``results`` the resumable ``runs.csv``, ``summary`` the table and
box plots, ``cli`` the command. Start with ``campaign``.
"""
