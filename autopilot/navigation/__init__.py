"""The navigation filter: the state the laws need, estimated from the simulated sensors
(docs/navigation.md). `model` (the prediction), `measurements` (what each sensor sees),
`tuning`, `ekf` (predict and update, pure), `history` (delayed fixes fused as old), `health`
(the estimate good enough or not), `params` (the failsafe's parameters), `intake` (the SITL's
sensor messages to an observation), `report` (the estimate as ODOMETRY, ESTIMATOR_STATUS)."""
