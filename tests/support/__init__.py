"""What the tests share: processes started and stopped by PID, a swarm on a test router, the
fuzzer, network-namespace hosts, a kinematic simulator and a bus observer."""
