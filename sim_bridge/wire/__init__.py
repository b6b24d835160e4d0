"""The MAVLink wire layer every process shares: UDP links, codecs, protocol servers.

``link`` is a MAVLink 2 endpoint on a UDP socket, and the router; ``codec`` the fast MAVLink 2
packer and parser on pymavlink's layouts; ``signing`` message signing; ``hil_codec`` and
``truth_record`` the HIL lockstep's messages and the ground-truth array; ``param_server`` and
``param_service`` the parameter protocol; ``ftp_server`` MAVLink FTP; ``statustext`` long
texts in chunks; ``lockstep_wait`` how a process waits for its peer; ``ports`` the port plan.

May import ``sim_bridge.common``, ``sim_bridge.plant`` and ``sim_bridge.sensors`` (the records
it encodes); nothing of ``fcu``, ``gcs``, ``logs`` or ``sitl``. Start with ``link``.
"""
