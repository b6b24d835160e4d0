"""The FCU's navigation estimator: a pure core, no I/O.

``ekf_params`` is the EKF2_*-style parameter table; ``measurements`` the sample shapes the
filter reads (the simulator's samples and the HIL decoder's both fit); ``error_state`` the
19-state error-state Kalman filter (prediction, fusion, gating; the VIO's drift among the
states); ``aiding`` the measurement models; ``alignment`` the levelling on the ground;
``output_predictor`` the current-time complementary filter; ``estimator`` the delayed fusion
horizon that ties them together and gives the controller a current
:class:`sim_bridge.common.state.VehicleState`; ``health`` what ESTIMATOR_STATUS and the
failsafes read (:class:`fcu.estimation.health.EstimatorStatus`).

May import ``sim_bridge.common`` and ``fcu.guidance``; nothing that talks to a socket, a file
or a log (pyproject.toml's import-linter contract).
"""
