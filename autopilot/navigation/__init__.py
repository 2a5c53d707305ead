"""The navigation filter: the state the laws need, estimated from the simulated sensors
(docs/navigation.md). `model` (the prediction), `measurements` (what each sensor sees),
`tuning`, `ekf` (predict and update, pure), `history` (delayed fixes fused as old), `health`
(the estimate good enough or not), `intake` (the SITL's sensor ticks to an observation)."""
