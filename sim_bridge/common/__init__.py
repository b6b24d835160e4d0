"""The common ground of every package: the vehicle state, frames, geodesy, parameters.

``state`` is the vehicle state every package passes around; ``rigid_body`` attitude kinematics;
``frames`` the ENU/NED and FLU/FRD conversions (the one place they happen); ``geodesy`` the
Mars sphere and local tangent planes; ``params`` the declared parameter tables; ``lti`` linear-
system discretisation; ``fast_init`` the faster constructor of the per-step records;
``strict_json`` JSON without NaN or duplicate keys; ``tracking_metrics`` the tracking figures
of a flight (the in-process report and the log's report add them up the same way);
``speed_factor``, ``stop_signal``, ``gc_tuning`` and ``step_costs`` what each process's command
line and loop use.

Imports nothing of this project outside itself. Start with ``state`` and ``frames``.
"""
