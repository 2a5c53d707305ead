"""What a run is flown against and measured by: the seed's reference trajectories, the tracking
metrics (settle times, bands) and the run summary. Shared by the ground station and the studies;
imports only `wire` (it is above `wire`, below both of its users)."""
